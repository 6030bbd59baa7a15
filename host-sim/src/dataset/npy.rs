//! NumPy `.npy` reader (format versions 1.0, 2.0, 3.0), 2-D numeric arrays only.
//!
//! Layout: the magic `\x93NUMPY`, major and minor version bytes, the header length (u16 LE
//! for version 1, u32 LE for 2 and 3), the header (a Python dict literal, Latin-1 for
//! versions 1 and 2, UTF-8 for 3) with keys `descr`, `fortran_order`, `shape`, then the
//! raw array data.
//!
//! Hand-written, not a crate (both tried on the hostile fixtures in `tests/fixtures`):
//! `npyz` multiplies the shape unchecked and panics on a hostile shape; `ndarray-npy`
//! 0.10's header parser takes time exponential in bracket nesting (minutes at 25
//! levels) and overflows the stack on deep headers.

use super::{is_nodata, DatasetError, RawGrid, Result, MAX_GRID_CELLS};

/// Largest header accepted, bytes (numpy's own limit for untrusted headers is 10 000).
const MAX_HEADER: usize = 1 << 16;
/// Deepest nesting accepted in the header literal.
const MAX_DEPTH: usize = 8;

/// The element types read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Dtype {
    F4 { big: bool },
    F8 { big: bool },
    U1,
    U2 { big: bool },
}

impl Dtype {
    fn parse(descr: &str) -> Option<Self> {
        Some(match descr {
            "<f4" => Dtype::F4 { big: false },
            ">f4" => Dtype::F4 { big: true },
            "<f8" => Dtype::F8 { big: false },
            ">f8" => Dtype::F8 { big: true },
            "|u1" | "<u1" | ">u1" => Dtype::U1,
            "<u2" => Dtype::U2 { big: false },
            ">u2" => Dtype::U2 { big: true },
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Dtype::U1 => 1,
            Dtype::U2 { .. } => 2,
            Dtype::F4 { .. } => 4,
            Dtype::F8 { .. } => 8,
        }
    }

    /// Element `b` (`size()` bytes; missing bytes read as 0) as f64.
    fn read(self, b: &[u8]) -> f64 {
        match self {
            Dtype::U1 => arr::<1>(b)[0] as f64,
            Dtype::U2 { big: false } => u16::from_le_bytes(arr(b)) as f64,
            Dtype::U2 { big: true } => u16::from_be_bytes(arr(b)) as f64,
            Dtype::F4 { big: false } => f32::from_le_bytes(arr(b)) as f64,
            Dtype::F4 { big: true } => f32::from_be_bytes(arr(b)) as f64,
            Dtype::F8 { big: false } => f64::from_le_bytes(arr(b)),
            Dtype::F8 { big: true } => f64::from_be_bytes(arr(b)),
        }
    }
}

/// The first `N` bytes of `b` (zero-padded), without a panic path.
fn arr<const N: usize>(b: &[u8]) -> [u8; N] {
    let mut x = [0u8; N];
    for (d, s) in x.iter_mut().zip(b) {
        *d = *s;
    }
    x
}

/// A Python literal as found in npy headers.
#[derive(Debug, Clone, PartialEq)]
enum Lit {
    Str(String),
    Bool(bool),
    Nothing,
    Int(u64),
    Seq(Vec<Lit>),
    Dict(Vec<(Lit, Lit)>),
}

impl Lit {
    fn describe(&self) -> String {
        match self {
            Lit::Str(s) => format!("'{s}'"),
            Lit::Bool(b) => if *b { "True" } else { "False" }.to_string(),
            Lit::Nothing => "None".to_string(),
            Lit::Int(n) => n.to_string(),
            Lit::Seq(v) => {
                let items: Vec<String> = v.iter().map(Lit::describe).collect();
                if v.len() == 1 {
                    format!("({},)", items[0])
                } else {
                    format!("({})", items.join(", "))
                }
            }
            Lit::Dict(_) => "{...}".to_string(),
        }
    }
}

/// A recursive-descent parser for the header's dict literal.
struct Parser<'a> {
    s: &'a [char],
    pos: usize,
}

impl Parser<'_> {
    fn skip_ws(&mut self) {
        while self.pos < self.s.len() && self.s[self.pos].is_whitespace() {
            self.pos += 1;
        }
    }

    fn peek(&mut self) -> Option<char> {
        self.skip_ws();
        self.s.get(self.pos).copied()
    }

    fn expect(&mut self, c: char) -> std::result::Result<(), String> {
        match self.peek() {
            Some(x) if x == c => {
                self.pos += 1;
                Ok(())
            }
            Some(x) => Err(format!(
                "expected '{c}' at character {}, found '{x}'",
                self.pos
            )),
            None => Err(format!("expected '{c}', found the end of the header")),
        }
    }

    fn value(&mut self, depth: usize) -> std::result::Result<Lit, String> {
        if depth > MAX_DEPTH {
            return Err("header nested too deeply".to_string());
        }
        match self.peek() {
            None => Err("header ends where a value was expected".to_string()),
            Some('{') => {
                self.pos += 1;
                let mut items = Vec::new();
                loop {
                    if self.peek() == Some('}') {
                        self.pos += 1;
                        return Ok(Lit::Dict(items));
                    }
                    let k = self.value(depth + 1)?;
                    self.expect(':')?;
                    let v = self.value(depth + 1)?;
                    items.push((k, v));
                    match self.peek() {
                        Some(',') => self.pos += 1,
                        Some('}') => {}
                        _ => return Err("expected ',' or '}' in the header dict".to_string()),
                    }
                }
            }
            Some(open @ ('(' | '[')) => {
                let close = if open == '(' { ')' } else { ']' };
                self.pos += 1;
                let mut items = Vec::new();
                loop {
                    if self.peek() == Some(close) {
                        self.pos += 1;
                        return Ok(Lit::Seq(items));
                    }
                    items.push(self.value(depth + 1)?);
                    match self.peek() {
                        Some(',') => self.pos += 1,
                        Some(c) if c == close => {}
                        _ => return Err(format!("expected ',' or '{close}' in the header")),
                    }
                }
            }
            Some(q @ ('\'' | '"')) => {
                self.pos += 1;
                let mut out = String::new();
                loop {
                    let c = *self
                        .s
                        .get(self.pos)
                        .ok_or_else(|| "unterminated string in the header".to_string())?;
                    self.pos += 1;
                    if c == q {
                        return Ok(Lit::Str(out));
                    }
                    if c == '\\' {
                        let e = *self
                            .s
                            .get(self.pos)
                            .ok_or_else(|| "unterminated string in the header".to_string())?;
                        self.pos += 1;
                        out.push(e);
                    } else {
                        out.push(c);
                    }
                }
            }
            Some(c) if c.is_ascii_digit() => {
                let mut n: u64 = 0;
                while let Some(d) = self.s.get(self.pos).and_then(|c| c.to_digit(10)) {
                    n = n
                        .checked_mul(10)
                        .and_then(|n| n.checked_add(d as u64))
                        .ok_or_else(|| "integer too large in the header".to_string())?;
                    self.pos += 1;
                }
                // Python 2 headers wrote longs as `3L`.
                if matches!(self.s.get(self.pos), Some('L') | Some('l')) {
                    self.pos += 1;
                }
                Ok(Lit::Int(n))
            }
            Some(c) if c.is_ascii_alphabetic() => {
                let start = self.pos;
                while self
                    .s
                    .get(self.pos)
                    .is_some_and(|c| c.is_ascii_alphanumeric())
                {
                    self.pos += 1;
                }
                let word: String = self.s[start..self.pos].iter().collect();
                match word.as_str() {
                    "True" => Ok(Lit::Bool(true)),
                    "False" => Ok(Lit::Bool(false)),
                    "None" => Ok(Lit::Nothing),
                    w => Err(format!("unexpected '{w}' in the header")),
                }
            }
            Some(c) => Err(format!(
                "unexpected character '{}' in the header",
                c.escape_default()
            )),
        }
    }
}

/// Parse a `.npy` file's bytes into a grid (`file` names it in errors and provenance).
/// Non-finite values and values equal to `nodata` become no-data.
pub fn read_npy(bytes: &[u8], file: &str, nodata: Option<f64>) -> Result<RawGrid> {
    let err = |message: String| DatasetError::Format {
        file: file.to_string(),
        message,
    };
    if bytes.len() < 8 || &bytes[..6] != b"\x93NUMPY" {
        return Err(err("not a NumPy .npy file (bad magic)".to_string()));
    }
    let (major, minor) = (bytes[6], bytes[7]);
    let (hlen, start) = match major {
        1 if bytes.len() >= 10 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        1..=3 => return Err(err("truncated before the header length".to_string())),
        _ => {
            return Err(err(format!(
                "unsupported .npy format version {major}.{minor} (want 1, 2 or 3)"
            )))
        }
    };
    if hlen > MAX_HEADER {
        return Err(err(format!(
            "header of {hlen} bytes is longer than the {MAX_HEADER}-byte limit"
        )));
    }
    let end = start + hlen;
    if bytes.len() < end {
        return Err(err(format!(
            "truncated header: needs {end} bytes, file has {}",
            bytes.len()
        )));
    }
    let raw = &bytes[start..end];
    let chars: Vec<char> = if major == 3 {
        std::str::from_utf8(raw)
            .map_err(|_| err("header is not UTF-8".to_string()))?
            .chars()
            .collect()
    } else {
        raw.iter().map(|&b| b as char).collect() // Latin-1
    };
    let mut p = Parser { s: &chars, pos: 0 };
    let lit = p.value(0).map_err(|m| err(format!("bad header: {m}")))?;
    if p.peek().is_some() {
        return Err(err("bad header: text after the dict".to_string()));
    }
    let Lit::Dict(items) = lit else {
        return Err(err("bad header: not a dict".to_string()));
    };
    let get = |key: &str| {
        items
            .iter()
            .find(|(k, _)| *k == Lit::Str(key.to_string()))
            .map(|(_, v)| v)
            .ok_or_else(|| err(format!("header has no '{key}'")))
    };
    let dtype = match get("descr")? {
        Lit::Str(d) => Dtype::parse(d).ok_or_else(|| {
            err(format!(
                "unsupported dtype '{d}' (want float32 or float64: '<f4', '>f4', '<f8', \
                 '>f8'; '|u1', '<u2', '>u2' are also read)"
            ))
        })?,
        other => {
            return Err(err(format!(
                "unsupported structured dtype {} (want float32 or float64)",
                other.describe()
            )))
        }
    };
    let fortran = match get("fortran_order")? {
        Lit::Bool(b) => *b,
        other => {
            return Err(err(format!(
                "fortran_order is {}, not True or False",
                other.describe()
            )))
        }
    };
    let shape = get("shape")?;
    let dims: Vec<u64> = match shape {
        Lit::Seq(v) => v
            .iter()
            .map(|d| match d {
                Lit::Int(n) => Ok(*n),
                _ => Err(err(format!("shape {} is not integers", shape.describe()))),
            })
            .collect::<Result<_>>()?,
        _ => return Err(err(format!("shape {} is not a tuple", shape.describe()))),
    };
    let [rows, cols] = dims[..] else {
        return Err(err(format!(
            "shape {} is {}-D (want a 2-D grid)",
            shape.describe(),
            dims.len()
        )));
    };
    let too_big = || {
        err(format!(
            "shape ({rows}, {cols}) is more than {MAX_GRID_CELLS} cells"
        ))
    };
    let rows = usize::try_from(rows).map_err(|_| too_big())?;
    let cols = usize::try_from(cols).map_err(|_| too_big())?;
    if rows == 0 || cols == 0 {
        return Err(err(format!("empty shape ({rows}, {cols})")));
    }
    let n = rows
        .checked_mul(cols)
        .filter(|&n| n <= MAX_GRID_CELLS)
        .ok_or_else(too_big)?;
    let size = dtype.size();
    let need = n * size;
    let data = &bytes[end..];
    if data.len() < need {
        return Err(err(format!(
            "truncated data: shape ({rows}, {cols}) needs {need} bytes, file has {}",
            data.len()
        )));
    }
    if data.len() > need {
        return Err(err(format!(
            "{} bytes after the data (shape ({rows}, {cols}) needs {need})",
            data.len() - need
        )));
    }
    let stored_f32 = matches!(dtype, Dtype::F4 { .. });
    let mut values = vec![f64::NAN; n];
    for (k, chunk) in data.chunks_exact(size).enumerate() {
        let (r, c) = if fortran {
            (k % rows, k / rows)
        } else {
            (k / cols, k % cols)
        };
        let v = dtype.read(chunk);
        values[r * cols + c] = if is_nodata(v, nodata, stored_f32) {
            f64::NAN
        } else {
            v
        };
    }
    Ok(RawGrid {
        rows,
        cols,
        values,
        source: file.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn npy(header: &str, data: &[u8]) -> Vec<u8> {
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
    fn python2_longs_and_u2() {
        let data: Vec<u8> = [1u16, 2, 3, 65535]
            .iter()
            .flat_map(|v| v.to_be_bytes())
            .collect();
        let b = npy(
            "{'descr': '>u2', 'fortran_order': False, 'shape': (2L, 2L), }",
            &data,
        );
        let g = read_npy(&b, "t.npy", Some(65535.0)).unwrap();
        assert_eq!((g.rows, g.cols), (2, 2));
        assert_eq!(&g.values[..3], &[1.0, 2.0, 3.0]);
        assert!(g.values[3].is_nan());
    }

    #[test]
    fn messages_name_file_and_problem() {
        let b = npy(
            "{'descr': '<i2', 'fortran_order': False, 'shape': (1, 1), }",
            &[0, 0],
        );
        assert_eq!(
            read_npy(&b, "data/x.npy", None).unwrap_err().to_string(),
            "data/x.npy: unsupported dtype '<i2' (want float32 or float64: '<f4', '>f4', \
             '<f8', '>f8'; '|u1', '<u2', '>u2' are also read)"
        );
        let b = npy(
            "{'descr': '<f8', 'fortran_order': False, 'shape': (4,), }",
            &[0; 32],
        );
        let e = read_npy(&b, "v.npy", None).unwrap_err().to_string();
        assert_eq!(e, "v.npy: shape (4,) is 1-D (want a 2-D grid)");
        let b = npy(
            "{'descr': [('a', '<f4')], 'fortran_order': False, 'shape': (1, 1), }",
            &[0; 4],
        );
        let e = read_npy(&b, "s.npy", None).unwrap_err().to_string();
        assert!(e.contains("structured dtype"), "{e}");
    }
}
