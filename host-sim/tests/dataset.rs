//! Dataset loaders, fitting, normalisation and built-ins. Fixtures in `tests/fixtures/` were
//! written by numpy / tifffile (`tests/fixtures/make_fixtures.py`); TIFF and PNG round trips
//! are written here with the `tiff` and `image` encoders. Nothing beyond cargo is needed.

mod support;

use std::io::Cursor;
use std::path::Path;
use support::fixture;

use qipp_sim::dataset::{
    builtin, builtin_names, fit, load, load_raw, read_npy, read_png, read_tiff, synthetic, Channel,
    DatasetError, Field, Fit, LoadOptions, Normalise, RawGrid,
};
use rand_core::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use tiff::encoder::{colortype, compression, TiffEncoder};
use tiff::tags::Tag;

fn read_fixture(name: &str) -> Vec<u8> {
    std::fs::read(fixture(name)).unwrap()
}

/// The fixtures' grid: 10 r + c (+ 0.5 for floats), NaN at (1, 2) for floats.
fn expected(rows: usize, cols: usize, float: bool) -> Vec<f64> {
    let mut v = Vec::new();
    for r in 0..rows {
        for c in 0..cols {
            let x = (10 * r + c) as f64 + if float { 0.5 } else { 0.0 };
            v.push(if float && (r, c) == (1, 2) {
                f64::NAN
            } else {
                x
            });
        }
    }
    v
}

/// Equal including NaN positions.
fn same(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .all(|(x, y)| (x.is_nan() && y.is_nan()) || x == y)
}

// ---- npy -------------------------------------------------------------------------------

#[test]
fn npy_written_by_numpy() {
    for (name, float) in [
        ("f4_c.npy", true),
        ("f8_fortran.npy", true),
        ("f4_be_v2.npy", true),
        ("f8_v3.npy", true),
    ] {
        let g = read_npy(&read_fixture(name), name, None).unwrap();
        assert_eq!((g.rows, g.cols), (3, 4), "{name}");
        assert!(
            same(&g.values, &expected(3, 4, float)),
            "{name}: {:?}",
            g.values
        );
    }
    for name in ["u1.npy", "u2.npy"] {
        let g = read_npy(&read_fixture(name), name, None).unwrap();
        assert_eq!((g.rows, g.cols), (2, 3));
        assert!(same(&g.values, &expected(2, 3, false)), "{name}");
    }
}

#[test]
fn npy_user_nodata_and_load_raw() {
    let opts = LoadOptions {
        nodata: Some(0.5),
        ..Default::default()
    };
    let g = load_raw(&fixture("f4_c.npy"), &opts).unwrap();
    assert!(g.values[0].is_nan() && g.values[6].is_nan());
    assert_eq!(g.values.iter().filter(|v| v.is_nan()).count(), 2);
    assert!(g.source.ends_with("f4_c.npy"));
}

#[test]
fn npy_rejects_clearly() {
    let e = read_npy(&read_fixture("i2.npy"), "data/x.npy", None).unwrap_err();
    assert!(matches!(e, DatasetError::Format { .. }));
    assert!(
        e.to_string()
            .starts_with("data/x.npy: unsupported dtype '<i2' (want float32 or float64"),
        "{e}"
    );
    let e = read_npy(&read_fixture("f4_3d.npy"), "c.npy", None).unwrap_err();
    assert_eq!(
        e.to_string(),
        "c.npy: shape (2, 2, 2) is 3-D (want a 2-D grid)"
    );
    let e = read_npy(b"PK\x03\x04 not numpy", "z.npy", None).unwrap_err();
    assert_eq!(e.to_string(), "z.npy: not a NumPy .npy file (bad magic)");
    let mut v9 = read_fixture("f4_c.npy");
    v9[6] = 9;
    let e = read_npy(&v9, "v.npy", None).unwrap_err().to_string();
    assert_eq!(
        e,
        "v.npy: unsupported .npy format version 9.0 (want 1, 2 or 3)"
    );
}

/// A v1 .npy with this header text (padded) and data.
fn npy_with(header: &str, data: &[u8]) -> Vec<u8> {
    let mut h = header.as_bytes().to_vec();
    while !(10 + h.len() + 1).is_multiple_of(64) {
        h.push(b' ');
    }
    h.push(b'\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(h.len() as u16).to_le_bytes());
    out.extend_from_slice(&h);
    out.extend_from_slice(data);
    out
}

#[test]
fn npy_hostile_headers_are_errors() {
    let cases = [
        "{'descr': '<f4', 'fortran_order': False, 'shape': (99999999999, 99999999999), }",
        "{'descr': '<f4', 'fortran_order': False, 'shape': (99999999999999999999999, 1), }",
        "{'descr': '<f4', 'fortran_order': False, 'shape': (-1, 2), }",
        "{'descr': '<f4', 'fortran_order': False, 'shape': (0, 2), }",
        "{'descr': '<f4', 'fortran_order': 0, 'shape': (1, 1), }",
        "{'descr': '<f4', 'shape': (1, 1), }",
        "{'descr': '<f4', 'fortran_order': False, 'shape': (1, 1), } trailing",
        "{'descr': '<f4', 'fortran_order': False, 'shape': ((((((((((1,),),),),),),),),),), }",
        "{'descr': '<f4, 'fortran_order': False, 'shape': (1, 1), }",
        "['descr', '<f4']",
        "",
    ];
    for h in cases {
        let b = npy_with(h, &[0; 4]);
        let e = read_npy(&b, "h.npy", None).unwrap_err();
        assert!(e.to_string().starts_with("h.npy: "), "{h}: {e}");
    }
    // Extra and missing data bytes.
    let good = "{'descr': '<f4', 'fortran_order': False, 'shape': (1, 2), }";
    assert!(read_npy(&npy_with(good, &[0; 8]), "h.npy", None).is_ok());
    let e = read_npy(&npy_with(good, &[0; 7]), "h.npy", None).unwrap_err();
    assert!(e.to_string().contains("truncated data"), "{e}");
    let e = read_npy(&npy_with(good, &[0; 9]), "h.npy", None).unwrap_err();
    assert!(e.to_string().contains("after the data"), "{e}");
}

#[test]
fn npy_truncated_or_corrupt_never_panics() {
    let good = read_fixture("f8_v3.npy");
    for n in 0..good.len() {
        assert!(read_npy(&good[..n], "t.npy", None).is_err(), "prefix {n}");
    }
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
    for _ in 0..20_000 {
        let mut b = read_fixture("f4_c.npy");
        for _ in 0..1 + rng.next_u64() % 4 {
            let k = (rng.next_u64() % b.len() as u64) as usize;
            b[k] = rng.next_u64() as u8;
        }
        let _ = read_npy(&b, "m.npy", None);
    }
}

// ---- TIFF ------------------------------------------------------------------------------

fn f32_grid() -> Vec<f32> {
    // 6 columns x 4 rows; -9999 = no-data at (r 2, c 3).
    let mut v: Vec<f32> = (0..24).map(|k| k as f32 * 0.25).collect();
    v[2 * 6 + 3] = -9999.0;
    v
}

#[test]
fn tiff_lzw_and_deflate_round_trip_with_gdal_nodata() {
    for which in ["lzw", "deflate"] {
        let mut buf = Cursor::new(Vec::new());
        {
            let mut enc = TiffEncoder::new(&mut buf).unwrap();
            macro_rules! write {
                ($c:expr) => {{
                    let mut img = enc
                        .new_image_with_compression::<colortype::Gray32Float, _>(6, 4, $c)
                        .unwrap();
                    img.encoder().write_tag(Tag::GdalNodata, "-9999").unwrap();
                    img.rows_per_strip(1).unwrap();
                    img.write_data(&f32_grid()).unwrap();
                }};
            }
            if which == "lzw" {
                write!(compression::Lzw);
            } else {
                write!(compression::Deflate::default());
            }
        }
        let bytes = buf.into_inner();
        // The file really is compressed as asked (5 = LZW, 8 = Adobe deflate).
        let mut dec = tiff::decoder::Decoder::new(Cursor::new(&bytes)).unwrap();
        let method = dec.get_tag_u32(Tag::Compression).unwrap();
        assert_eq!(method, if which == "lzw" { 5 } else { 8 });

        let g = read_tiff(&bytes, which, None, None).unwrap();
        assert_eq!((g.rows, g.cols), (4, 6));
        let want: Vec<f64> = f32_grid()
            .iter()
            .map(|&v| if v == -9999.0 { f64::NAN } else { v as f64 })
            .collect();
        assert!(same(&g.values, &want), "{which}");
        // A user no-data value adds to the tag's.
        let g = read_tiff(&bytes, which, None, Some(0.25)).unwrap();
        assert_eq!(g.values.iter().filter(|v| v.is_nan()).count(), 2);
    }
}

#[test]
fn tiff_integer_samples_bands_and_pages() {
    // u16 and i16 pages in one file; band = page when pixels have one sample.
    let mut buf = Cursor::new(Vec::new());
    {
        let mut enc = TiffEncoder::new(&mut buf).unwrap();
        let u: Vec<u16> = (0..6).map(|k| 1000 + k).collect();
        enc.write_image_with_compression::<colortype::Gray16, _>(3, 2, compression::Lzw, &u)
            .unwrap();
        let i: Vec<i16> = (0..6).map(|k| -5 + k).collect();
        enc.write_image::<colortype::GrayI16>(3, 2, &i).unwrap();
        let b: Vec<u8> = (0..6).map(|k| 200 + k).collect();
        enc.write_image::<colortype::Gray8>(3, 2, &b).unwrap();
    }
    let bytes = buf.into_inner();
    let g = read_tiff(&bytes, "p.tif", None, None).unwrap();
    assert_eq!(g.values, [1000.0, 1001.0, 1002.0, 1003.0, 1004.0, 1005.0]);
    let g = read_tiff(&bytes, "p.tif", Some(2), Some(-5.0)).unwrap();
    assert!(g.values[0].is_nan());
    assert_eq!(&g.values[1..], [-4.0, -3.0, -2.0, -1.0, 0.0]);
    assert_eq!(g.source, "p.tif band 2");
    let g = read_tiff(&bytes, "p.tif", Some(3), None).unwrap();
    assert_eq!(g.values[5], 205.0);
    let e = read_tiff(&bytes, "p.tif", Some(4), None).unwrap_err();
    assert_eq!(
        e.to_string(),
        "p.tif: band 4: the file has 3 image(s) of one sample each"
    );
    assert!(read_tiff(&bytes, "p.tif", Some(0), None).is_err());

    // RGB: band = sample.
    let mut buf = Cursor::new(Vec::new());
    let rgb: Vec<u8> = (0..2 * 2 * 3).map(|k| k as u8).collect();
    TiffEncoder::new(&mut buf)
        .unwrap()
        .write_image_with_compression::<colortype::RGB8, _>(
            2,
            2,
            compression::Deflate::default(),
            &rgb,
        )
        .unwrap();
    let bytes = buf.into_inner();
    let g = read_tiff(&bytes, "c.tif", Some(3), None).unwrap();
    assert_eq!(g.values, [2.0, 5.0, 8.0, 11.0]);
    let e = read_tiff(&bytes, "c.tif", Some(4), None).unwrap_err();
    assert_eq!(
        e.to_string(),
        "c.tif: band 4: the image has 3 samples per pixel"
    );
}

#[test]
fn tiff_planar_deflate_from_tifffile() {
    let bytes = read_fixture("planar_rgb16_deflate.tif");
    for band in 1..=3u32 {
        let g = read_tiff(&bytes, "planar.tif", Some(band), None).unwrap();
        assert_eq!((g.rows, g.cols), (5, 4));
        let s = (band - 1) as f64;
        let mut want = expected(5, 4, false);
        want.iter_mut().for_each(|v| *v += 1000.0 * s);
        want[0] = f64::NAN; // GDAL_NODATA 65535
        assert!(same(&g.values, &want), "band {band}: {:?}", g.values);
    }
}

#[test]
fn tiff_multiband_gray_is_a_clear_error() {
    let e = read_tiff(&read_fixture("multiband_gray.tif"), "m.tif", Some(2), None).unwrap_err();
    let s = e.to_string();
    assert!(s.starts_with("m.tif: 3-sample grayscale TIFF"), "{s}");
    assert!(s.contains("gdal_translate -b K"), "{s}");
}

#[test]
fn tiff_truncated_or_corrupt_never_panics() {
    let mut buf = Cursor::new(Vec::new());
    {
        let mut enc = TiffEncoder::new(&mut buf).unwrap();
        let mut img = enc
            .new_image_with_compression::<colortype::Gray32Float, _>(6, 4, compression::Lzw)
            .unwrap();
        img.encoder().write_tag(Tag::GdalNodata, "-9999").unwrap();
        img.write_data(&f32_grid()).unwrap();
    }
    let good = buf.into_inner();
    for n in 0..good.len() {
        let _ = read_tiff(&good[..n], "t.tif", None, None);
    }
    let planar = read_fixture("planar_rgb16_deflate.tif");
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
    for round in 0..4000 {
        let mut b = if round % 2 == 0 {
            good.clone()
        } else {
            planar.clone()
        };
        for _ in 0..1 + rng.next_u64() % 4 {
            let k = (rng.next_u64() % b.len() as u64) as usize;
            b[k] = rng.next_u64() as u8;
        }
        let band = Some(1 + (rng.next_u64() % 3) as u32);
        let _ = read_tiff(&b, "m.tif", band, None);
    }
    let e = read_tiff(b"II*\0garbage", "g.tif", None, None).unwrap_err();
    assert!(e.to_string().starts_with("g.tif: TIFF"), "{e}");
}

// ---- PNG -------------------------------------------------------------------------------

fn png_bytes(img: image::DynamicImage) -> Vec<u8> {
    let mut out = Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

#[test]
fn png_channels_alpha_and_luminance() {
    // 2 x 1 RGBA: the second pixel is transparent.
    let rgba = image::RgbaImage::from_raw(2, 1, vec![10, 20, 30, 255, 40, 50, 60, 0]).unwrap();
    let bytes = png_bytes(image::DynamicImage::ImageRgba8(rgba));
    let pick = |c| read_png(&bytes, "i.png", c, None).unwrap().values;
    assert_eq!(pick(Some(Channel::R))[0], 10.0);
    assert_eq!(pick(Some(Channel::G))[0], 20.0);
    assert_eq!(pick(Some(Channel::B))[0], 30.0);
    assert_eq!(pick(Some(Channel::Index(3)))[0], 30.0);
    assert_eq!(pick(Some(Channel::A))[0], 255.0);
    let lum = 0.2126 * 10.0 + 0.7152 * 20.0 + 0.0722 * 30.0;
    assert_eq!(pick(None)[0], lum);
    assert_eq!(pick(Some(Channel::Gray))[0], lum);
    assert!(pick(None)[1].is_nan() && pick(Some(Channel::R))[1].is_nan());
    let e = read_png(&bytes, "i.png", Some(Channel::Index(5)), None);
    assert!(e.is_err());

    // 16-bit gray keeps its scale; colour channels are errors; user no-data applies.
    let g16 =
        image::ImageBuffer::<image::Luma<u16>, _>::from_raw(3, 1, vec![0u16, 300, 65535]).unwrap();
    let bytes = png_bytes(image::DynamicImage::ImageLuma16(g16));
    let g = read_png(&bytes, "g.png", None, Some(0.0)).unwrap();
    assert!(g.values[0].is_nan());
    assert_eq!(&g.values[1..], [300.0, 65535.0]);
    let e = read_png(&bytes, "g.png", Some(Channel::R), None).unwrap_err();
    assert_eq!(
        e.to_string(),
        "g.png: channel r: a gray image has no colour channels"
    );
    let e = read_png(&bytes, "g.png", Some(Channel::A), None).unwrap_err();
    assert_eq!(
        e.to_string(),
        "g.png: channel a: a gray image has no alpha channel"
    );
    let e = read_png(b"\x89PNG\r\n\x1a\nbroken", "b.png", None, None).unwrap_err();
    assert!(e.to_string().starts_with("b.png: PNG"), "{e}");
}

#[test]
fn png_truncated_or_corrupt_never_panics() {
    let rgba = image::RgbaImage::from_fn(9, 7, |x, y| image::Rgba([x as u8, y as u8, 3, 255]));
    let good = png_bytes(image::DynamicImage::ImageRgba8(rgba));
    for n in 0..good.len() {
        let _ = read_png(&good[..n], "t.png", None, None);
    }
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
    for _ in 0..3000 {
        let mut b = good.clone();
        let k = (rng.next_u64() % b.len() as u64) as usize;
        b[k] = rng.next_u64() as u8;
        let _ = read_png(&b, "m.png", Some(Channel::B), None);
    }
}

#[test]
fn load_dispatches_by_extension_and_checks_options() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("lake.PNG");
    let img = image::GrayImage::from_fn(4, 4, |x, y| image::Luma([(x * 10 + y) as u8]));
    std::fs::write(&p, png_bytes(image::DynamicImage::ImageLuma8(img))).unwrap();
    let opts = LoadOptions {
        normalise: Normalise::Divide(255.0),
        ..Default::default()
    };
    let f = load(p.to_str().unwrap(), &opts, 4, 4).unwrap();
    assert_eq!(f.name, "lake.PNG");
    // Top image row (y = 0 in the image) is the top raster row j = 3.
    assert_eq!(f.value(1, 3), Some(10.0 / 255.0));
    assert_eq!(f.value(1, 0), Some(13.0 / 255.0));

    let with_band = LoadOptions {
        band: Some(2),
        ..Default::default()
    };
    let e = load(p.to_str().unwrap(), &with_band, 4, 4).unwrap_err();
    assert!(
        e.to_string().ends_with("band applies to TIFF files only"),
        "{e}"
    );
    let e = load("data/x.jpg", &LoadOptions::default(), 4, 4).unwrap_err();
    assert_eq!(
        e.to_string(),
        "data/x.jpg: unknown file extension (want .npy, .tif, .tiff or .png)"
    );
    let e = load("nosuch-dataset", &LoadOptions::default(), 4, 4).unwrap_err();
    assert!(matches!(e, DatasetError::UnknownBuiltin { .. }));
    assert!(e.to_string().contains("st-clair"), "{e}");
    let e = load("/nonexistent/x.npy", &LoadOptions::default(), 4, 4).unwrap_err();
    assert!(matches!(e, DatasetError::Io { .. }), "{e}");
    let e = load("synthetic-A", &LoadOptions::default(), 0, 4).unwrap_err();
    assert!(matches!(e, DatasetError::Raster { nx: 0, ny: 4 }));
    let big = qipp_sim::dataset::MAX_FIELD_SIDE + 1;
    let e = load("synthetic-A", &LoadOptions::default(), big, 4).unwrap_err();
    assert!(matches!(e, DatasetError::Raster { .. }));
}

// ---- fit and normalise -----------------------------------------------------------------

fn raw(rows: usize, cols: usize) -> RawGrid {
    RawGrid {
        rows,
        cols,
        values: (0..rows * cols).map(|k| k as f64).collect(),
        source: "g".to_string(),
    }
}

#[test]
fn fit_puts_the_top_row_at_max_y() {
    // Same size: a vertical flip, nothing else.
    let g = raw(3, 4); // value = 4 r + c
    let f = fit(&g, 4, 3, Fit::Stretch).unwrap();
    for j in 0..3 {
        for i in 0..4 {
            assert_eq!(f.value(i, j), Some((4 * (2 - j) + i) as f64));
        }
    }
    // Upsampling by 2: each cell becomes a 2 x 2 block.
    let f = fit(&g, 8, 6, Fit::Stretch).unwrap();
    assert_eq!(f.value(0, 5), Some(0.0)); // top-left pixel = file's first cell
    assert_eq!(f.value(7, 0), Some(11.0)); // bottom-right = last cell
    assert_eq!(f.value(3, 3), Some(5.0)); // row 1 from top (j 2..=3), column 1
                                          // Downsampling picks the cell under each pixel centre.
    let g = raw(4, 4);
    let f = fit(&g, 2, 2, Fit::Stretch).unwrap();
    assert_eq!(f.values, [13.0, 15.0, 5.0, 7.0]);
    // Crop: rows 1..3, columns 2..4 of the file, then stretched.
    let f = fit(
        &g,
        2,
        2,
        Fit::Crop {
            row0: 1,
            col0: 2,
            rows: 2,
            cols: 2,
        },
    )
    .unwrap();
    assert_eq!(f.values, [10.0, 11.0, 6.0, 7.0]);
    let e = fit(
        &g,
        2,
        2,
        Fit::Crop {
            row0: 3,
            col0: 0,
            rows: 2,
            cols: 2,
        },
    )
    .unwrap_err();
    assert_eq!(
        e.to_string(),
        "g: crop:3,0,2,2 is not inside the 4 x 4 (rows x cols) grid"
    );
    assert!(fit(&g, 2, qipp_sim::dataset::MAX_FIELD_SIDE + 1, Fit::Stretch).is_err());
}

#[test]
fn fit_orientation_from_a_file() {
    // The npy fixture, row 0 = 0.5 1.5 2.5 3.5, lands on the raster's top row.
    let opts = LoadOptions {
        normalise: Normalise::None,
        ..Default::default()
    };
    let f = load(fixture("f4_c.npy").to_str().unwrap(), &opts, 4, 3).unwrap();
    assert_eq!(f.value(0, 2), Some(0.5));
    assert_eq!(f.value(3, 0), Some(23.5));
    assert_eq!(f.value(2, 1), None); // the NaN at file (1, 2)
    assert_eq!(f.data_count(), 11);
    let m = f.mask();
    assert_eq!(m.no_data_count(), 1);
    assert!(m.is_no_data(4 + 2));
}

#[test]
fn normalisation() {
    let mk = |values: Vec<f64>| Field {
        nx: values.len(),
        ny: 1,
        values,
        name: "n".into(),
        source: String::new(),
    };
    let mut f = mk(vec![2.0, f64::NAN, 4.0, 3.0]);
    Normalise::MinMax.apply(&mut f).unwrap();
    assert!(same(&f.values, &[0.0, f64::NAN, 1.0, 0.5]));
    let mut f = mk(vec![255.0, 51.0]);
    "divide:255"
        .parse::<Normalise>()
        .unwrap()
        .apply(&mut f)
        .unwrap();
    assert_eq!(f.values, [1.0, 0.2]);
    let mut f = mk(vec![7.0, 9.0]);
    "none".parse::<Normalise>().unwrap().apply(&mut f).unwrap();
    assert_eq!(f.values, [7.0, 9.0]);
    let e = Normalise::MinMax
        .apply(&mut mk(vec![3.0, f64::NAN, 3.0]))
        .unwrap_err();
    assert!(matches!(e, DatasetError::Constant { value, .. } if value == 3.0));
    assert!(e.to_string().contains("constant field"), "{e}");
    let e = Normalise::MinMax
        .apply(&mut mk(vec![f64::NAN]))
        .unwrap_err();
    assert!(matches!(e, DatasetError::NoData { .. }));
    let e = "divide:zero".parse::<Normalise>().unwrap_err();
    assert_eq!(
        e.to_string(),
        "bad normalisation 'divide:zero': want minmax, none or divide:X (X finite and > 0)"
    );
    assert!("MinMax".parse::<Normalise>().is_ok());
}

#[test]
fn all_no_data_is_an_error_whatever_the_normalisation() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("land.png");
    let img = image::RgbaImage::from_pixel(3, 3, image::Rgba([1, 2, 3, 0]));
    std::fs::write(&p, png_bytes(image::DynamicImage::ImageRgba8(img))).unwrap();
    for normalise in [Normalise::MinMax, Normalise::None] {
        let opts = LoadOptions {
            normalise,
            ..Default::default()
        };
        let e = load(p.to_str().unwrap(), &opts, 3, 3).unwrap_err();
        assert!(matches!(e, DatasetError::NoData { .. }), "{e}");
    }
}

#[test]
fn options_serialise_as_strings() {
    let opts = LoadOptions {
        band: Some(2),
        channel: Some(Channel::B),
        nodata: Some(-9999.0),
        fit: "crop:1,2,3,4".parse().unwrap(),
        normalise: Normalise::Divide(255.0),
    };
    let s = serde_json::to_string(&opts).unwrap();
    assert_eq!(
        s,
        r#"{"band":2,"channel":"b","nodata":-9999.0,"fit":"crop:1,2,3,4","normalise":"divide:255"}"#
    );
    assert_eq!(serde_json::from_str::<LoadOptions>(&s).unwrap(), opts);
    assert_eq!(
        serde_json::from_str::<LoadOptions>("{}").unwrap(),
        LoadOptions::default()
    );
    assert!(serde_json::from_str::<LoadOptions>(r#"{"normalise":"max"}"#).is_err());
}

// ---- built-ins ---------------------------------------------------------------------------

/// FNV-1a over the values' bits: pins the generator bit for bit.
fn fnv(values: &[f64]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for v in values {
        for b in v.to_bits().to_le_bytes() {
            h ^= b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    }
    h
}

#[test]
fn synthetic_matches_an_independent_implementation() {
    let text = std::fs::read_to_string(fixture("synthetic_expected.json")).unwrap();
    let cases: serde_json::Value = serde_json::from_str(&text).unwrap();
    for case in cases.as_array().unwrap() {
        let seed: u64 = case["seed"].as_str().unwrap().parse().unwrap();
        let (nx, ny) = (
            case["nx"].as_u64().unwrap() as usize,
            case["ny"].as_u64().unwrap() as usize,
        );
        let f = builtin(&format!("synthetic:{seed}"), nx, ny).unwrap();
        let land = case["land"].as_u64().unwrap() as usize;
        assert_eq!(nx * ny - f.data_count(), land, "seed {seed}");
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs();
        let lo = f.data_values().fold(f64::INFINITY, f64::min);
        let hi = f.data_values().fold(f64::NEG_INFINITY, f64::max);
        assert!(close(lo, case["min"].as_f64().unwrap()), "seed {seed} min");
        assert!(close(hi, case["max"].as_f64().unwrap()), "seed {seed} max");
        for p in case["pixels"].as_array().unwrap() {
            let (i, j) = (
                p["i"].as_u64().unwrap() as usize,
                p["j"].as_u64().unwrap() as usize,
            );
            match p["value"].as_f64() {
                None => assert_eq!(f.value(i, j), None, "seed {seed} ({i}, {j})"),
                Some(v) => assert!(
                    f.value(i, j).is_some_and(|x| close(x, v)),
                    "seed {seed} ({i}, {j}): {:?} vs {v}",
                    f.value(i, j)
                ),
            }
        }
    }
}

#[test]
fn synthetic_is_deterministic_and_lake_like() {
    let a = builtin("synthetic-A", 125, 125).unwrap();
    let mut one = builtin("synthetic:1", 125, 125).unwrap();
    one.name = "synthetic-A".into();
    assert!(a == one, "synthetic-A is synthetic:1");
    assert!(a == builtin("synthetic-A", 125, 125).unwrap());
    let b = builtin("synthetic-B", 125, 125).unwrap();
    assert!(!same(&a.values, &b.values));
    // Pinned bit for bit: a change here changes every study result.
    assert_eq!(fnv(&a.values), 0x2f1c_7086_9fde_722e, "synthetic-A hash");
    assert_eq!(fnv(&b.values), 0x0c33_19ad_5e02_637f, "synthetic-B hash");
    for seed in 0..50u64 {
        let f = synthetic::generate(seed, 125, 125).unwrap();
        let land = 1.0 - f.data_count() as f64 / (125.0 * 125.0);
        assert!((0.04..=0.16).contains(&land), "seed {seed}: land {land}");
        let mut d: Vec<f64> = f.data_values().collect();
        d.sort_by(f64::total_cmp);
        let q = |p: f64| d[((d.len() - 1) as f64 * p) as usize];
        // Skewed: the upper tail is longer than the lower.
        assert!(q(0.99) - q(0.5) > q(0.5) - q(0.01), "seed {seed}");
        assert!(d[0] > 1.0 && d[d.len() - 1] < 70.0, "seed {seed}");
    }
    let e = load(
        "synthetic-A",
        &LoadOptions {
            fit: Fit::Crop {
                row0: 0,
                col0: 0,
                rows: 2,
                cols: 2,
            },
            ..Default::default()
        },
        125,
        125,
    )
    .unwrap_err();
    assert!(e.to_string().contains("no grid to crop"), "{e}");
    let e = builtin("synthetic:-1", 10, 10).unwrap_err();
    assert!(matches!(e, DatasetError::Parse { .. }), "{e}");
}

#[test]
fn st_clair_is_built_in() {
    let f = builtin("st-clair", 125, 125).unwrap();
    let water = f.data_count() as f64 / (125.0 * 125.0);
    assert!((0.5..0.7).contains(&water), "water {water}");
    let lo = f.data_values().fold(f64::INFINITY, f64::min);
    let hi = f.data_values().fold(f64::NEG_INFINITY, f64::max);
    assert!(lo > 0.03 && hi < 0.6, "{lo} {hi}"); // metres
    assert!(f.source.contains("public domain"));
    // The grid is cropped to the water's bounding box: every edge has water somewhere.
    assert!((0..125).any(|i| f.value(i, 124).is_some()));
    assert!((0..125).any(|i| f.value(i, 0).is_some()));
    // North up: the file's first row (the north tip, 2 water cells at columns 38-39 of
    // 85) is the raster's top row; its last (the south shore, 19 cells) the bottom row.
    let water_in_row = |j| (0..125).filter(|&i| f.value(i, j).is_some()).count();
    assert_eq!(water_in_row(124), 3);
    assert_eq!(water_in_row(0), 28);
    assert!((56..=58).all(|i| f.value(i, 124).is_some()));
    let n = load("st-clair", &LoadOptions::default(), 125, 125).unwrap();
    assert_eq!(n.data_count(), f.data_count());
    assert_eq!(n.data_values().fold(f64::NEG_INFINITY, f64::max), 1.0);
    // Cropping the embedded grid works like a file's.
    let crop = LoadOptions {
        fit: "crop:10,10,40,40".parse().unwrap(),
        ..Default::default()
    };
    assert!(load("st-clair", &crop, 25, 25).is_ok());
    let nodata = LoadOptions {
        nodata: Some(0.0),
        ..Default::default()
    };
    assert!(load("st-clair", &nodata, 25, 25).is_err());
    for (name, about) in builtin_names() {
        assert!(builtin(name, 25, 25).is_ok(), "{name}");
        assert!(!about.is_empty());
    }
}

// ---- the real Baltic field (../shared beside the checkout) -----------------------------

#[test]
fn baltic_chlorophyll_loads() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/baltic-chl/chl-2021-04-16.npy");
    if !p.exists() {
        eprintln!("skipping: {} not found", p.display());
        return;
    }
    let g = load_raw(&p, &LoadOptions::default()).unwrap();
    assert_eq!((g.rows, g.cols), (142, 290));
    let nan = g.values.iter().filter(|v| v.is_nan()).count() as f64 / g.values.len() as f64;
    assert!((0.03..0.2).contains(&nan), "no-data fraction {nan}");
    let f = load(p.to_str().unwrap(), &LoadOptions::default(), 125, 125).unwrap();
    assert_eq!(f.name, "chl-2021-04-16.npy");
    assert!(f.data_count() > 100 * 100);
    let lo = f.data_values().fold(f64::INFINITY, f64::min);
    let hi = f.data_values().fold(f64::NEG_INFINITY, f64::max);
    assert_eq!((lo, hi), (0.0, 1.0));
}
