//! PNG reader on the `image` crate: one channel (or the luminance) as a grid.

use std::fmt;
use std::io::Cursor;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::str::FromStr;

use image::{DynamicImage, ImageFormat, ImageReader};
use serde::{Deserialize, Serialize};

use super::{is_nodata, DatasetError, RawGrid, Result, MAX_GRID_CELLS};

/// Which PNG channel becomes the field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum Channel {
    /// The gray channel of a gray image; the Rec. 709 luminance
    /// `0.2126 R + 0.7152 G + 0.0722 B` of a colour one. `"gray"` (or `"grey"`).
    #[default]
    Gray,
    /// Red. `"r"`.
    R,
    /// Green. `"g"`.
    G,
    /// Blue (nearest the paper's 400 nm channel). `"b"`.
    B,
    /// Alpha. `"a"`.
    A,
    /// The K-th stored channel, 1-based (gray, alpha / R, G, B, alpha). `"K"`.
    Index(u8),
}

const CHANNEL_EXPECTED: &str = "r, g, b, a, gray or a channel number 1-4";

impl FromStr for Channel {
    type Err = DatasetError;
    fn from_str(s: &str) -> Result<Self> {
        let t = s.trim().to_ascii_lowercase();
        Ok(match t.as_str() {
            "gray" | "grey" => Channel::Gray,
            "r" | "red" => Channel::R,
            "g" | "green" => Channel::G,
            "b" | "blue" => Channel::B,
            "a" | "alpha" => Channel::A,
            _ => match t.parse::<u8>() {
                Ok(k @ 1..=4) => Channel::Index(k),
                _ => {
                    return Err(DatasetError::Parse {
                        what: "channel",
                        input: s.to_string(),
                        expected: CHANNEL_EXPECTED,
                    })
                }
            },
        })
    }
}

impl TryFrom<String> for Channel {
    type Error = DatasetError;
    fn try_from(s: String) -> Result<Self> {
        s.parse()
    }
}

impl fmt::Display for Channel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Channel::Gray => f.write_str("gray"),
            Channel::R => f.write_str("r"),
            Channel::G => f.write_str("g"),
            Channel::B => f.write_str("b"),
            Channel::A => f.write_str("a"),
            Channel::Index(k) => write!(f, "{k}"),
        }
    }
}

impl From<Channel> for String {
    fn from(c: Channel) -> String {
        c.to_string()
    }
}

/// The channel layouts a PNG decodes to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Layout {
    Gray,
    GrayA,
    Rgb,
    Rgba,
}

impl Layout {
    fn channels(self) -> usize {
        match self {
            Layout::Gray => 1,
            Layout::GrayA => 2,
            Layout::Rgb => 3,
            Layout::Rgba => 4,
        }
    }
    fn name(self) -> &'static str {
        match self {
            Layout::Gray => "gray",
            Layout::GrayA => "gray+alpha",
            Layout::Rgb => "RGB",
            Layout::Rgba => "RGBA",
        }
    }
    fn alpha(self) -> Option<usize> {
        match self {
            Layout::GrayA => Some(1),
            Layout::Rgba => Some(3),
            _ => None,
        }
    }
}

/// What is read from each pixel's samples.
enum Pick {
    Sample(usize),
    Luminance,
}

fn samples(img: DynamicImage) -> Option<(Vec<f64>, Layout)> {
    fn f<T: Copy + Into<f64>>(v: Vec<T>) -> Vec<f64> {
        v.into_iter().map(Into::into).collect()
    }
    Some(match img {
        DynamicImage::ImageLuma8(b) => (f(b.into_raw()), Layout::Gray),
        DynamicImage::ImageLumaA8(b) => (f(b.into_raw()), Layout::GrayA),
        DynamicImage::ImageRgb8(b) => (f(b.into_raw()), Layout::Rgb),
        DynamicImage::ImageRgba8(b) => (f(b.into_raw()), Layout::Rgba),
        DynamicImage::ImageLuma16(b) => (f(b.into_raw()), Layout::Gray),
        DynamicImage::ImageLumaA16(b) => (f(b.into_raw()), Layout::GrayA),
        DynamicImage::ImageRgb16(b) => (f(b.into_raw()), Layout::Rgb),
        DynamicImage::ImageRgba16(b) => (f(b.into_raw()), Layout::Rgba),
        _ => return None,
    })
}

/// Read `channel` (default [`Channel::Gray`]) of a PNG's bytes into a grid, on the file's
/// scale (0-255 or 0-65535). Pixels with alpha = 0 and values equal to `nodata` are no-data.
pub fn read_png(
    bytes: &[u8],
    file: &str,
    channel: Option<Channel>,
    nodata: Option<f64>,
) -> Result<RawGrid> {
    match catch_unwind(AssertUnwindSafe(|| read(bytes, file, channel, nodata))) {
        Ok(r) => r,
        Err(_) => Err(DatasetError::Format {
            file: file.to_string(),
            message: "PNG decoder failed on malformed data".to_string(),
        }),
    }
}

fn read(
    bytes: &[u8],
    file: &str,
    channel: Option<Channel>,
    nodata: Option<f64>,
) -> Result<RawGrid> {
    let err = |message: String| DatasetError::Format {
        file: file.to_string(),
        message,
    };
    let mut reader = ImageReader::with_format(Cursor::new(bytes), ImageFormat::Png);
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(1 << 14);
    limits.max_image_height = Some(1 << 14);
    limits.max_alloc = Some((MAX_GRID_CELLS * 8) as u64);
    reader.limits(limits);
    let img = reader.decode().map_err(|e| err(format!("PNG: {e}")))?;
    let (cols, rows) = (img.width() as usize, img.height() as usize);
    let n = rows * cols;
    if n == 0 || n > MAX_GRID_CELLS {
        return Err(err(format!(
            "{cols} x {rows} image is empty or more than {MAX_GRID_CELLS} pixels"
        )));
    }
    let (data, layout) =
        samples(img).ok_or_else(|| err("unsupported PNG pixel type".to_string()))?;
    let nch = layout.channels();
    if data.len() != n * nch {
        return Err(err(format!(
            "decoded {} samples for {cols} x {rows} x {nch}",
            data.len()
        )));
    }
    let channel = channel.unwrap_or_default();
    let colour = matches!(layout, Layout::Rgb | Layout::Rgba);
    let no = |what: &str| DatasetError::Option {
        file: file.to_string(),
        message: format!("channel {channel}: a {} image has no {what}", layout.name()),
    };
    let pick = match channel {
        Channel::Gray if colour => Pick::Luminance,
        Channel::Gray => Pick::Sample(0),
        Channel::R if colour => Pick::Sample(0),
        Channel::G if colour => Pick::Sample(1),
        Channel::B if colour => Pick::Sample(2),
        Channel::R | Channel::G | Channel::B => return Err(no("colour channels")),
        Channel::A => Pick::Sample(layout.alpha().ok_or_else(|| no("alpha channel"))?),
        Channel::Index(k) if (1..=nch).contains(&(k as usize)) => Pick::Sample(k as usize - 1),
        Channel::Index(_) => return Err(no("such channel")),
    };
    let values = data
        .chunks_exact(nch)
        .map(|px| {
            if layout.alpha().is_some_and(|a| px[a] == 0.0) {
                return f64::NAN;
            }
            let v = match pick {
                Pick::Sample(s) => px[s],
                Pick::Luminance => 0.2126 * px[0] + 0.7152 * px[1] + 0.0722 * px[2],
            };
            if is_nodata(v, nodata, false) {
                f64::NAN
            } else {
                v
            }
        })
        .collect();
    let source = match channel {
        Channel::Gray if !colour => file.to_string(),
        _ => format!("{file} channel {channel}"),
    };
    Ok(RawGrid {
        rows,
        cols,
        values,
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn channel_parse_round_trips() {
        for s in ["gray", "r", "g", "b", "a", "1", "4"] {
            assert_eq!(s.parse::<Channel>().unwrap().to_string(), s);
        }
        for s in ["0", "5", "x", ""] {
            assert!(s.parse::<Channel>().is_err(), "{s}");
        }
    }
}
