//! Where an image comes from: a [`Camera`] is triggered at a cell and polled until its
//! image is there, so the flight loop keeps the MAVLink link serviced while a real
//! camera exposes. [`SimCamera`] reads the dataset as `qipp run` does (the same noise
//! draws, so the same mission flies bit for bit); [`FileCamera`] hands each shot to an
//! external process through files.
//!
//! # The file camera's protocol
//! For its `k`-th shot (`k` from 0, five digits; a failed shot's number is not used
//! again) the companion writes
//! `DIR/trigger-0000k.txt`, one line `drone step col row x_m y_m north east down`
//! (the shot; metres), and waits for `DIR/image-0000k.txt`: `cam_x * cam_y` numbers
//! (5 x 5 = 25 for the paper's camera) separated by spaces, tabs or newlines, in
//! footprint order (row-major, x fastest, the first value at the cell's min-x, min-y
//! corner), each a normalised value or `nan` for no-data; `#` starts a comment. Write it
//! to another name and rename it into place, so it is never read half-written. A bad
//! file is refused with its path, line and problem; the cell is then skipped and
//! everything measured before is kept.

use crate::dataset::Field;
use crate::mission::camera_image;
use qipp_core::geometry::{Cell, Workspace};
use std::path::{Path, PathBuf};

use super::pilot::Ned;

/// One shot: what the camera is asked to image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shot {
    /// The shot's number, from 0: one per trigger, a failed shot's not used again.
    pub index: u32,
    /// Drone id.
    pub drone: u8,
    /// Mission step (moves made).
    pub step: u16,
    /// The cell.
    pub cell: Cell,
    /// Its centre in the workspace, m.
    pub centre_m: (f64, f64),
    /// Its centre in local NED, m.
    pub ned: Ned,
}

/// Why a camera gave no image.
#[derive(Debug)]
pub enum CameraError {
    /// A file could not be written or read.
    Io(PathBuf, std::io::Error),
    /// An image file is malformed: path, line (1-based, 0: the whole file), problem.
    BadFile(PathBuf, usize, String),
}

impl std::fmt::Display for CameraError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Io(p, e) => write!(f, "{}: {e}", p.display()),
            Self::BadFile(p, 0, why) => write!(f, "{}: {why}", p.display()),
            Self::BadFile(p, line, why) => write!(f, "{}: line {line}: {why}", p.display()),
        }
    }
}

impl std::error::Error for CameraError {}

/// A camera: [`Camera::trigger`] a shot, then [`Camera::poll`] until it gives the image
/// (footprint order, NaN = no-data). The flight loop times out a camera that never does.
pub trait Camera {
    /// Starts imaging `shot`.
    fn trigger(&mut self, shot: &Shot) -> Result<(), CameraError>;
    /// The image of the last triggered shot, once there (`Ok(None)`: not yet).
    fn poll(&mut self) -> Result<Option<Vec<f64>>, CameraError>;
}

/// The simulated camera: the dataset's values plus the mission's seeded noise, exactly
/// [`camera_image`] (what `qipp run` measures).
pub struct SimCamera {
    field: Field,
    ws: Workspace,
    noise_sd: f64,
    seed: u64,
    ready: Option<Vec<f64>>,
}

impl SimCamera {
    /// A camera over `field` with measurement noise `noise_sd` drawn from `seed`.
    pub fn new(field: Field, ws: Workspace, noise_sd: f64, seed: u64) -> Self {
        Self {
            field,
            ws,
            noise_sd,
            seed,
            ready: None,
        }
    }
}

impl Camera for SimCamera {
    fn trigger(&mut self, shot: &Shot) -> Result<(), CameraError> {
        self.ready = Some(camera_image(
            &self.field,
            &self.ws,
            shot.cell,
            self.noise_sd,
            self.seed,
            shot.drone,
            shot.step,
        ));
        Ok(())
    }

    fn poll(&mut self) -> Result<Option<Vec<f64>>, CameraError> {
        Ok(self.ready.take())
    }
}

/// The file camera (see the module docs for the protocol).
pub struct FileCamera {
    dir: PathBuf,
    pixels: usize,
    waiting: Option<PathBuf>,
}

impl FileCamera {
    /// A camera exchanging files in `dir`, whose images have `pixels` values.
    pub fn new(dir: &Path, pixels: usize) -> Self {
        Self {
            dir: dir.to_path_buf(),
            pixels,
            waiting: None,
        }
    }

    /// The trigger file of image `index`.
    pub fn trigger_path(dir: &Path, index: u32) -> PathBuf {
        dir.join(format!("trigger-{index:05}.txt"))
    }

    /// The image file of image `index`.
    pub fn image_path(dir: &Path, index: u32) -> PathBuf {
        dir.join(format!("image-{index:05}.txt"))
    }
}

/// Parses an image file's text: `pixels` numbers or `nan`, whitespace separated, `#`
/// comments. The error names the line (1-based; 0: the count) and the problem.
pub fn parse_image(text: &str, pixels: usize) -> Result<Vec<f64>, (usize, String)> {
    let mut values = Vec::with_capacity(pixels);
    for (k, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("");
        for word in line.split_whitespace() {
            let v: f64 = word
                .parse()
                .map_err(|_| (k + 1, format!("'{word}' is not a number or nan")))?;
            if v.is_infinite() {
                return Err((
                    k + 1,
                    format!("'{word}' is not finite (use nan for no-data)"),
                ));
            }
            values.push(v);
        }
    }
    if values.len() != pixels {
        return Err((
            0,
            format!(
                "{} values, want {pixels} (one per camera pixel)",
                values.len()
            ),
        ));
    }
    Ok(values)
}

impl Camera for FileCamera {
    fn trigger(&mut self, shot: &Shot) -> Result<(), CameraError> {
        let path = Self::trigger_path(&self.dir, shot.index);
        let line = format!(
            "{} {} {} {} {} {} {} {} {}\n",
            shot.drone,
            shot.step,
            shot.cell.col,
            shot.cell.row,
            shot.centre_m.0,
            shot.centre_m.1,
            shot.ned.n,
            shot.ned.e,
            shot.ned.d
        );
        crate::output::write_atomic(&path, line.as_bytes())
            .map_err(|e| CameraError::Io(path.clone(), std::io::Error::other(e.to_string())))?;
        self.waiting = Some(Self::image_path(&self.dir, shot.index));
        Ok(())
    }

    fn poll(&mut self) -> Result<Option<Vec<f64>>, CameraError> {
        let Some(path) = self.waiting.clone() else {
            return Ok(None);
        };
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => {
                self.waiting = None;
                return Err(CameraError::Io(path, e));
            }
        };
        self.waiting = None;
        parse_image(&text, self.pixels)
            .map(Some)
            .map_err(|(line, why)| CameraError::BadFile(path, line, why))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_values_nan_and_comments() {
        let text = "# drone 0 step 3\n0.1 0.2 nan 0.4 0.5\n".to_string()
            + &"0.5 0.5 0.5 0.5 0.5\n".repeat(4);
        let v = parse_image(&text, 25).unwrap();
        assert_eq!(v.len(), 25);
        assert!(v[2].is_nan());
        assert_eq!(v[0], 0.1);
    }

    #[test]
    fn a_bad_file_names_its_line_and_problem() {
        assert_eq!(
            parse_image("0.1 0.2\n0.3 abc\n", 4),
            Err((2, "'abc' is not a number or nan".into()))
        );
        assert_eq!(
            parse_image("0.1 0.2 0.3\n", 4),
            Err((0, "3 values, want 4 (one per camera pixel)".into()))
        );
        assert!(parse_image("inf 0 0 0", 4)
            .unwrap_err()
            .1
            .contains("not finite"));
    }

    #[test]
    fn the_file_camera_triggers_waits_and_reads() {
        let dir = tempfile::tempdir().unwrap();
        let mut cam = FileCamera::new(dir.path(), 4);
        let shot = Shot {
            index: 7,
            drone: 1,
            step: 3,
            cell: Cell::new(2, 5),
            centre_m: (8.0, 13.2),
            ned: Ned {
                n: 1.0,
                e: 2.0,
                d: -10.0,
            },
        };
        cam.trigger(&shot).unwrap();
        let trigger = std::fs::read_to_string(dir.path().join("trigger-00007.txt")).unwrap();
        assert_eq!(trigger, "1 3 2 5 8 13.2 1 2 -10\n");
        assert!(cam.poll().unwrap().is_none());
        std::fs::write(dir.path().join("image-00007.txt"), "1 2\n3 nan\n").unwrap();
        let v = cam.poll().unwrap().unwrap();
        assert_eq!(&v[..3], &[1.0, 2.0, 3.0]);
        // One image per trigger.
        assert!(cam.poll().unwrap().is_none());
        cam.trigger(&Shot { index: 8, ..shot }).unwrap();
        std::fs::write(dir.path().join("image-00008.txt"), "1 2 x 4\n").unwrap();
        let e = cam.poll().unwrap_err().to_string();
        assert!(
            e.contains("image-00008.txt: line 1: 'x' is not a number"),
            "{e}"
        );
    }
}
