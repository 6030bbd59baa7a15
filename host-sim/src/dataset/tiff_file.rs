//! TIFF / GeoTIFF reader on the `tiff` crate (0.9): one band as a grid.
//!
//! Band `K` (1-based, default 1): if the first image stores several samples per pixel
//! (RGB, RGBA; chunky or planar strips), `K` is the sample of that image; otherwise `K` is
//! the `K`-th image (page, IFD) of the file, and its first sample is read. GeoTIFF
//! georeferencing tags are ignored; GDAL_NODATA (tag 42113) marks no-data.
//!
//! Why `tiff` 0.9 and the `catch_unwind` stay: the current release (0.11.3, tried)
//! still panics on `tests/fixtures/overflow-ifd.tif` (a u32 overflow in its decoder)
//! and prints a leftover `dbg!` line on some corrupt files.

use std::io::Cursor;
use std::panic::{catch_unwind, AssertUnwindSafe};

use tiff::decoder::{ChunkType, Decoder, DecodingResult, Limits};
use tiff::tags::Tag;
use tiff::TiffError;

use super::{is_nodata, DatasetError, RawGrid, Result, MAX_GRID_CELLS};

/// Read band `band` (see the module docs) of a TIFF's bytes into a grid. Non-finite values,
/// the GDAL_NODATA value and `nodata` become no-data.
pub fn read_tiff(
    bytes: &[u8],
    file: &str,
    band: Option<u32>,
    nodata: Option<f64>,
) -> Result<RawGrid> {
    // The decoder is not ours: a panic on hostile bytes becomes an error too.
    match catch_unwind(AssertUnwindSafe(|| read(bytes, file, band, nodata))) {
        Ok(r) => r,
        Err(_) => Err(DatasetError::Format {
            file: file.to_string(),
            message: "TIFF decoder failed on malformed data".to_string(),
        }),
    }
}

fn read(bytes: &[u8], file: &str, band: Option<u32>, nodata: Option<f64>) -> Result<RawGrid> {
    let err = |message: String| DatasetError::Format {
        file: file.to_string(),
        message,
    };
    let terr = |e: TiffError| err(format!("TIFF: {e}"));
    let opt_err = |message: String| DatasetError::Option {
        file: file.to_string(),
        message,
    };
    let band = band.unwrap_or(1);
    if band == 0 {
        return Err(opt_err("band 0: bands count from 1".to_string()));
    }
    let mut limits = Limits::default();
    limits.decoding_buffer_size = MAX_GRID_CELLS * 8;
    let mut dec = Decoder::new(Cursor::new(bytes))
        .map_err(terr)?
        .with_limits(limits);

    let samples = |dec: &mut Decoder<Cursor<&[u8]>>| -> Result<u16> {
        Ok(dec
            .find_tag_unsigned::<u16>(Tag::SamplesPerPixel)
            .map_err(terr)?
            .unwrap_or(1))
    };
    let spp0 = samples(&mut dec)?;
    let (page, sample) = if spp0 > 1 {
        if band > spp0 as u32 {
            return Err(opt_err(format!(
                "band {band}: the image has {spp0} samples per pixel"
            )));
        }
        (0usize, band as usize - 1)
    } else {
        (band as usize - 1, 0usize)
    };
    if page > 0 && dec.seek_to_image(page).is_err() {
        let mut pages = 1;
        let mut d2 = Decoder::new(Cursor::new(bytes)).map_err(terr)?;
        while d2.more_images() && d2.next_image().is_ok() {
            pages += 1;
        }
        return Err(opt_err(format!(
            "band {band}: the file has {pages} image(s) of one sample each"
        )));
    }
    let spp = samples(&mut dec)?.max(1) as usize;

    let (w, h) = dec.dimensions().map_err(terr)?;
    let (cols, rows) = (w as usize, h as usize);
    let n = rows
        .checked_mul(cols)
        .filter(|&n| n > 0 && n <= MAX_GRID_CELLS)
        .ok_or_else(|| {
            err(format!(
                "{w} x {h} image is empty or more than {MAX_GRID_CELLS} pixels"
            ))
        })?;

    let bits = dec
        .find_tag_unsigned_vec::<u16>(Tag::BitsPerSample)
        .map_err(terr)?
        .unwrap_or_else(|| vec![1]);
    if let Some(b) = bits.iter().find(|b| ![8, 16, 32, 64].contains(*b)) {
        return Err(err(format!(
            "{b} bits per sample is not supported (want 8, 16, 32 or 64)"
        )));
    }
    let photometric = dec
        .find_tag_unsigned::<u16>(Tag::PhotometricInterpretation)
        .map_err(terr)?;
    if spp > 1 && matches!(photometric, Some(0) | Some(1)) {
        return Err(err(format!(
            "{spp}-sample grayscale TIFF (GDAL-style multi-band) is not readable by the tiff 0.9 \
             decoder (multi-sample images must be RGB or RGBA); extract one band first, e.g. \
             `gdal_translate -b K in.tif out.tif`, or save it as .npy"
        )));
    }
    if let Some(o) = dec
        .find_tag_unsigned::<u16>(Tag::Orientation)
        .map_err(terr)?
    {
        if o != 1 {
            return Err(err(format!(
                "orientation {o} is not supported (want 1, row 0 at the top)"
            )));
        }
    }
    let planar = dec
        .find_tag_unsigned::<u16>(Tag::PlanarConfiguration)
        .map_err(terr)?
        .unwrap_or(1)
        == 2;

    let gdal_nodata = match dec.find_tag(Tag::GdalNodata).map_err(terr)? {
        None => None,
        Some(_) => {
            let s = dec.get_tag_ascii_string(Tag::GdalNodata).map_err(terr)?;
            let t = s.trim_matches(|c: char| c == '\0' || c.is_whitespace());
            Some(t.parse::<f64>().map_err(|_| {
                err(format!(
                    "GDAL_NODATA tag '{}' is not a number",
                    t.escape_default()
                ))
            })?)
        }
    };

    let (raw, stored_f32) = if planar && sample > 0 {
        if dec.get_chunk_type() != ChunkType::Strip {
            return Err(err(format!(
                "band {band} of a tiled planar TIFF is not supported (only band 1)"
            )));
        }
        let strips = dec.strip_count().map_err(terr)? as usize;
        let per_band = strips / spp;
        let mut out = Vec::with_capacity(n);
        let mut f32s = false;
        for s in 0..per_band {
            let chunk = dec
                .read_chunk((sample * per_band + s) as u32)
                .map_err(terr)?;
            let (v, f) = to_f64(chunk);
            f32s = f;
            out.extend(v);
        }
        (out, f32s)
    } else {
        let (all, f) = to_f64(dec.read_image().map_err(terr)?);
        let stride = if planar { 1 } else { spp };
        if all.len() != n * stride {
            return Err(err(format!(
                "decoded {} samples, expected {} for {w} x {h} x {stride}",
                all.len(),
                n * stride
            )));
        }
        let offset = if planar { 0 } else { sample };
        (all.into_iter().skip(offset).step_by(stride).collect(), f)
    };
    if raw.len() != n {
        return Err(err(format!(
            "decoded {} values for a {w} x {h} band",
            raw.len()
        )));
    }
    let values = raw
        .into_iter()
        .map(|v| {
            let gdal = gdal_nodata.is_some_and(|g| v == g || (stored_f32 && v as f32 == g as f32));
            if gdal || is_nodata(v, nodata, stored_f32) {
                f64::NAN
            } else {
                v
            }
        })
        .collect();
    let source = if spp0 > 1 || page > 0 {
        format!("{file} band {band}")
    } else {
        file.to_string()
    };
    Ok(RawGrid {
        rows,
        cols,
        values,
        source,
    })
}

/// Samples as f64, and whether they were stored as f32.
fn to_f64(r: DecodingResult) -> (Vec<f64>, bool) {
    fn conv<T: Copy>(v: Vec<T>, f: impl Fn(T) -> f64) -> Vec<f64> {
        v.into_iter().map(f).collect()
    }
    match r {
        DecodingResult::U8(v) => (conv(v, f64::from), false),
        DecodingResult::U16(v) => (conv(v, f64::from), false),
        DecodingResult::U32(v) => (conv(v, f64::from), false),
        DecodingResult::U64(v) => (conv(v, |x| x as f64), false),
        DecodingResult::I8(v) => (conv(v, f64::from), false),
        DecodingResult::I16(v) => (conv(v, f64::from), false),
        DecodingResult::I32(v) => (conv(v, f64::from), false),
        DecodingResult::I64(v) => (conv(v, |x| x as f64), false),
        DecodingResult::F32(v) => (conv(v, f64::from), true),
        DecodingResult::F64(v) => (v, false),
    }
}
