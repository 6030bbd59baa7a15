//! Where the workspace lies in the autopilot's local NED frame: its `(0, 0)` corner, the
//! direction of its x axis and the survey altitude. The workspace's x and y axes are a
//! map's (y is 90 degrees counter-clockwise from x, seen from above), so with the x
//! axis heading `h` clockwise from north a workspace point `(x, y)` lies at
//!
//! ```text
//! north = n0 + x cos h + y sin h
//! east  = e0 + x sin h - y cos h
//! down  = -altitude
//! ```
//!
//! (heading 90: x east, y north).
//!
//! A corner given as latitude and longitude is placed from the autopilot's EKF origin
//! (its GPS_GLOBAL_ORIGIN) by [`ned_of_latlon`].

use super::pilot::Ned;
use qipp_core::geometry::{Cell, Workspace};

/// The workspace's place in local NED.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Placement {
    /// North of the workspace's `(0, 0)` corner, m.
    pub origin_n: f64,
    /// East of it, m.
    pub origin_e: f64,
    /// Direction of the workspace's x axis, degrees clockwise from north.
    pub heading_deg: f64,
    /// Survey altitude above the local origin, m (> 0).
    pub altitude_m: f64,
}

impl Placement {
    /// The workspace point `(x, y)` (m) at survey altitude.
    pub fn ned(&self, x: f64, y: f64) -> Ned {
        let h = self.heading_deg.to_radians();
        let (s, c) = h.sin_cos();
        Ned {
            n: self.origin_n + x * c + y * s,
            e: self.origin_e + x * s - y * c,
            d: -self.altitude_m,
        }
    }

    /// The centre of `cell` at survey altitude: where the drone images it.
    pub fn cell_target(&self, ws: &Workspace, cell: Cell) -> Ned {
        let (x, y) = ws.cell_centre_m(cell);
        self.ned(x, y)
    }

    /// The workspace's four corners (`(0,0)`, `(W,0)`, `(W,H)`, `(0,H)`): the geofence
    /// the autopilot should hold (every setpoint lies inside it).
    pub fn corners(&self, ws: &Workspace) -> [Ned; 4] {
        let (w, h) = (ws.raster.width_m, ws.raster.height_m);
        [
            self.ned(0.0, 0.0),
            self.ned(w, 0.0),
            self.ned(w, h),
            self.ned(0.0, h),
        ]
    }
}

/// Metres per degree of latitude: the WGS-84 equatorial radius, as ArduPilot scales
/// (`LOCATION_SCALING_FACTOR`); PX4's 6,371 km sphere differs by 0.1 % (0.1 m over a
/// 100 m workspace).
pub const M_PER_DEG: f64 = 6_378_137.0 * std::f64::consts::PI / 180.0;

/// North and east (m) of `point` from `origin`, both `(lat, lon)` in degrees:
/// equirectangular about the origin's latitude (a lake's workspace is a few hundred
/// metres; the error grows with the square of the distance).
pub fn ned_of_latlon(origin: (f64, f64), point: (f64, f64)) -> (f64, f64) {
    let n = (point.0 - origin.0) * M_PER_DEG;
    let mut dlon = point.1 - origin.1;
    if dlon > 180.0 {
        dlon -= 360.0;
    } else if dlon < -180.0 {
        dlon += 360.0;
    }
    (n, dlon * M_PER_DEG * origin.0.to_radians().cos())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latlon_offsets_are_metres_north_and_east() {
        let (n, e) = ned_of_latlon((47.0, 8.0), (47.001, 8.001));
        assert!((n - 111.3195).abs() < 1e-3, "{n}");
        assert!(
            (e - 111.3195 * 47f64.to_radians().cos()).abs() < 1e-3,
            "{e}"
        );
        // Across the antimeridian.
        let (_, e) = ned_of_latlon((0.0, 179.9995), (0.0, -179.9995));
        assert!((e - 0.001 * M_PER_DEG).abs() < 1e-6, "{e}");
    }

    fn close(a: Ned, b: Ned) -> bool {
        (a.n - b.n).abs() < 1e-9 && (a.e - b.e).abs() < 1e-9 && (a.d - b.d).abs() < 1e-9
    }

    #[test]
    fn heading_90_is_x_east_y_north() {
        let p = Placement {
            origin_n: 5.0,
            origin_e: -2.0,
            heading_deg: 90.0,
            altitude_m: 10.0,
        };
        assert!(close(
            p.ned(3.0, 4.0),
            Ned {
                n: 9.0,
                e: 1.0,
                d: -10.0
            }
        ));
    }

    #[test]
    fn heading_0_is_x_north_y_west() {
        let p = Placement {
            origin_n: 0.0,
            origin_e: 0.0,
            heading_deg: 0.0,
            altitude_m: 5.0,
        };
        assert!(close(
            p.ned(3.0, 4.0),
            Ned {
                n: 3.0,
                e: -4.0,
                d: -5.0
            }
        ));
    }

    #[test]
    fn cell_centres_are_a_cell_apart_and_inside_the_corners() {
        let ws = Workspace::paper();
        let p = Placement {
            origin_n: 0.0,
            origin_e: 0.0,
            heading_deg: 30.0,
            altitude_m: 10.0,
        };
        let a = p.cell_target(&ws, Cell::new(3, 4));
        let b = p.cell_target(&ws, Cell::new(4, 4));
        assert!((a.horizontal_to(&b) - 80.0 / 25.0).abs() < 1e-9);
        let c = p.corners(&ws);
        assert!((c[0].horizontal_to(&c[2]) - 100.0).abs() < 1e-9);
    }
}
