//! Observation frames: sizes, layout, round trips, corruption, truncation, forgery,
//! replay, policy, and never panicking on any input.

use proptest::prelude::*;
use qipp_core::config::{MAX_DRONES, MAX_IMAGE_PIXELS};
use qipp_core::geometry::Cell;
use qipp_core::wire::frame::field;
use qipp_core::wire::{
    crc::crc32c, dequantize, frame_len, quantize, Frame, MissionKey, ObservationFrame, Policy,
    Receiver, ReplayGuard, RxCounters, WireError, ALL_DRONES, CRC_LEN, MAC_LEN, MAX_CODE,
    MAX_FRAME_LEN, MIN_FRAME_LEN, NO_DATA, PAPER_FRAME_LEN, PAPER_SIGNED_FRAME_LEN, VALUE_MAX,
    VALUE_MIN, VALUE_STEP, VERSION,
};

const KEY: MissionKey = MissionKey::new([0x5a; 32]);
const OTHER_KEY: MissionKey = MissionKey::new([0xa5; 32]);

/// The reference 25-pixel frame: drone 2, boot epoch 1, seq 7, step 3, cell (4, 1),
/// codes 0, 1000, ..., 23000 and a no-data last pixel.
fn paper_frame() -> ObservationFrame {
    let mut codes = [0u16; 25];
    for (k, c) in codes.iter_mut().enumerate() {
        *c = k as u16 * 1000;
    }
    codes[24] = NO_DATA;
    ObservationFrame::new(2, 7, 3, Cell::new(4, 1), 5, 5, &codes)
        .unwrap()
        .with_boot(1)
}

fn encode(frame: &ObservationFrame, key: Option<&MissionKey>) -> Vec<u8> {
    let mut buf = [0u8; MAX_FRAME_LEN];
    let n = match key {
        Some(k) => frame.encode_signed(k, &mut buf),
        None => frame.encode(&mut buf),
    }
    .unwrap();
    buf[..n].to_vec()
}

/// Rewrites the CRC trailer so a hand-edited frame gets past the integrity check.
fn fix_crc(bytes: &mut [u8]) {
    let n = bytes.len() - CRC_LEN;
    let crc = crc32c(&bytes[..n]);
    bytes[n..].copy_from_slice(&crc.to_le_bytes());
}

/// Re-signs and re-CRCs a hand-edited signed frame (what a key holder could do).
fn fix_mac_and_crc(bytes: &mut [u8], key: &MissionKey) {
    let body = bytes.len() - CRC_LEN - MAC_LEN;
    let tag = key.tag(&bytes[..body]);
    bytes[body..body + MAC_LEN].copy_from_slice(&tag);
    fix_crc(bytes);
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

// ---------------------------------------------------------------- sizes and layout

#[test]
fn sizes_are_as_documented() {
    assert_eq!(MAX_FRAME_LEN, 155);
    assert_eq!(MIN_FRAME_LEN, 22);
    assert_eq!(PAPER_FRAME_LEN, 70);
    assert_eq!(PAPER_SIGNED_FRAME_LEN, 76);
    // An IEEE 802.15.4 payload is 127 bytes; leave room for a MAC header.
    const { assert!(PAPER_SIGNED_FRAME_LEN <= 127 && PAPER_SIGNED_FRAME_LEN < 100) };
    let f = paper_frame();
    assert_eq!(encode(&f, None).len(), 70);
    assert_eq!(encode(&f, Some(&KEY)).len(), 76);
    assert_eq!(f.encoded_len(false), 70);
    assert_eq!(f.encoded_len(true), 76);
}

#[test]
fn max_frame_len_is_the_largest_frame() {
    let mut largest = 0;
    for cam_x in 1..=8u8 {
        for cam_y in 1..=8u8 {
            let n = cam_x as usize * cam_y as usize;
            let f = ObservationFrame::new(
                15,
                u32::MAX,
                u16::MAX,
                Cell::new(63, 63),
                cam_x,
                cam_y,
                &vec![NO_DATA; n],
            )
            .unwrap();
            for key in [None, Some(&KEY)] {
                let bytes = encode(&f, key);
                assert_eq!(bytes.len(), frame_len(n, key.is_some()));
                largest = largest.max(bytes.len());
            }
        }
    }
    assert_eq!(largest, MAX_FRAME_LEN);
    assert_eq!(frame_len(MAX_IMAGE_PIXELS, true), MAX_FRAME_LEN);
}

#[test]
fn fields_sit_where_the_spec_says() {
    let f = paper_frame();
    for key in [None, Some(&KEY)] {
        let b = encode(&f, key);
        assert_eq!(b[field::VERSION], VERSION);
        assert_eq!(b[field::FLAGS], key.is_some() as u8);
        assert_eq!(b[field::SENDER], 2);
        assert_eq!(b[field::BOOT], 1u16.to_le_bytes());
        assert_eq!(b[field::SEQ], 7u32.to_le_bytes());
        assert_eq!(b[field::STEP], 3u16.to_le_bytes());
        assert_eq!((b[field::CELL_COL], b[field::CELL_ROW]), (4, 1));
        assert_eq!((b[field::CAM_X], b[field::CAM_Y]), (5, 5));
        assert_eq!(b[field::PIXEL_LEN], 50);
        assert_eq!(&b[16..18], &0u16.to_le_bytes());
        assert_eq!(&b[18..20], &1000u16.to_le_bytes());
        assert_eq!(&b[64..66], &NO_DATA.to_le_bytes());
        let frame = Frame::new_checked(&b).unwrap();
        assert_eq!(frame.body().len(), 66);
        assert_eq!(frame.mac().map(<[u8]>::len), key.map(|_| MAC_LEN));
        assert_eq!(frame.crc(), crc32c(&b[..b.len() - 4]));
    }
    // 64 pixels: the byte count 128 takes a two-byte varint.
    let big = ObservationFrame::new(0, 0, 0, Cell::new(0, 0), 8, 8, &[0; 64]).unwrap();
    let b = encode(&big, None);
    assert_eq!(&b[15..17], &[0x80, 0x01]);
}

/// The 25-pixel frames byte for byte (`docs/wire-format.md` shows the same bytes). A
/// change here is a layout change: bump `VERSION`. CRC and MAC were checked against
/// independent implementations (Python `hmac`, a bitwise CRC-32C).
#[test]
fn golden_paper_frames() {
    let f = paper_frame();
    assert_eq!(hex(&encode(&f, None)), golden("unsigned"));
    assert_eq!(hex(&encode(&f, Some(&KEY))), golden("signed"));
    assert_eq!(
        ObservationFrame::decode(&unhex(&golden("unsigned"))),
        Ok(f.clone())
    );
    assert_eq!(
        ObservationFrame::decode_verified(
            &unhex(&golden("signed")),
            Some(&KEY),
            Policy::RequireSigned,
        ),
        Ok(f)
    );
}

/// The golden frames, as `core/tests/vectors/make_wire_vectors.py` computes them
/// without qipp (Python `hmac`, a bitwise CRC-32C) into `vectors/wire_v2.txt`: header
/// `02 00 02 0100 07000000 0300 04 01 05 05`, byte count `32`, 25 codes, CRC; the signed
/// one with flags `01` and the MAC (key `5a` x 32) before its CRC.
fn golden(which: &str) -> String {
    let text = include_str!("vectors/wire_v2.txt");
    let line = text
        .lines()
        .find(|l| l.split_whitespace().next() == Some(which))
        .unwrap();
    line.split_whitespace().nth(2).unwrap().to_string()
}

fn unhex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

// ---------------------------------------------------------------- round trips

fn arb_frame() -> impl Strategy<Value = ObservationFrame> {
    (1..=8u8, 1..=8u8).prop_flat_map(|(cx, cy)| {
        let n = cx as usize * cy as usize;
        (
            0..MAX_DRONES as u8,
            any::<u32>(),
            any::<u16>(),
            0..64u8,
            0..64u8,
            prop::collection::vec(
                prop_oneof![Just(NO_DATA), Just(0), Just(MAX_CODE), any::<u16>()],
                n,
            ),
        )
            .prop_map(move |(s, seq, step, c, r, px)| {
                ObservationFrame::new(s, seq, step, Cell::new(c, r), cx, cy, &px).unwrap()
            })
    })
}

proptest! {
    #[test]
    fn round_trip_any_shape(f in arb_frame()) {
        for key in [None, Some(&KEY)] {
            let b = encode(&f, key);
            prop_assert_eq!(b.len(), f.encoded_len(key.is_some()));
            prop_assert_eq!(&ObservationFrame::decode(&b).unwrap(), &f);
            let policy = Policy::AcceptUnsigned;
            prop_assert_eq!(&ObservationFrame::decode_verified(&b, Some(&KEY), policy).unwrap(), &f);
            // Canonical: what decodes re-encodes to the same bytes.
            let again = ObservationFrame::decode(&b).unwrap();
            prop_assert_eq!(encode(&again, key), b);
        }
    }

    #[test]
    fn decode_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..200)) {
        let _ = ObservationFrame::decode(&bytes);
        let _ = ObservationFrame::decode_verified(&bytes, Some(&KEY), Policy::AcceptUnsigned);
        let _ = ObservationFrame::decode_verified(&bytes, None, Policy::RequireSigned);
        let mut rx = Receiver::new(Some(KEY), Policy::AcceptUnsigned, ALL_DRONES);
        prop_assert!(rx.receive(&bytes).is_err() || rx.counters().accepted == 1);
    }

    /// Arbitrary edits of a valid frame with the CRC (and MAC) fixed up reach the
    /// body parser: still no panic, and whatever decodes re-encodes to the same bytes.
    #[test]
    fn edited_frames_never_panic(
        f in arb_frame(),
        signed in any::<bool>(),
        edits in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..6),
        cut in 0..3usize,
        extra in prop::collection::vec(any::<u8>(), 0..3),
    ) {
        let key = if signed { Some(&KEY) } else { None };
        let mut b = encode(&f, key);
        let trailer = CRC_LEN + if signed { MAC_LEN } else { 0 };
        let mut body = b[..b.len() - trailer].to_vec();
        for (i, v) in edits {
            let i = i.index(body.len());
            body[i] = v;
        }
        body.truncate(body.len().saturating_sub(cut));
        body.extend_from_slice(&extra);
        b = body;
        b.extend_from_slice(&[0; MAC_LEN][..trailer - CRC_LEN]);
        b.extend_from_slice(&[0; CRC_LEN]);
        if b[field::FLAGS] & 1 == 1 && b.len() >= CRC_LEN + MAC_LEN {
            fix_mac_and_crc(&mut b, &KEY);
        } else {
            fix_crc(&mut b);
        }
        for policy in [Policy::AcceptUnsigned, Policy::RequireSigned] {
            if let Ok(g) = ObservationFrame::decode_verified(&b, Some(&KEY), policy) {
                let signed_now = Frame::new_checked(&b).unwrap().is_signed();
                prop_assert_eq!(encode(&g, if signed_now { Some(&KEY) } else { None }), b.clone());
            }
        }
        let _ = ObservationFrame::decode(&b);
    }

    #[test]
    fn quantize_error_is_half_a_step(v in VALUE_MIN..=VALUE_MAX) {
        let back = dequantize(quantize(v)).unwrap();
        prop_assert!((back - v).abs() <= VALUE_STEP / 2.0, "v {v} back {back}");
    }

    #[test]
    fn quantize_saturates_outside(v in prop_oneof![-1e300..VALUE_MIN, VALUE_MAX..1e300]) {
        let q = quantize(v);
        prop_assert!(q == 0 || q == MAX_CODE);
    }
}

#[test]
fn quantize_inverts_every_code() {
    for q in 0..=MAX_CODE {
        let v = dequantize(q).unwrap();
        assert_eq!(quantize(v), q);
        // Just inside the half-step either side still lands on q.
        if q > 0 {
            assert_eq!(quantize(v - VALUE_STEP * 0.499), q);
        }
        if q < MAX_CODE {
            assert_eq!(quantize(v + VALUE_STEP * 0.499), q);
        }
    }
    assert_eq!(dequantize(NO_DATA), None);
    assert_eq!(quantize(f64::NAN), NO_DATA);
}

#[test]
fn values_round_trip_with_no_data() {
    for n in 1..=MAX_IMAGE_PIXELS {
        let (cx, cy) = (1..=8usize)
            .flat_map(|x| (1..=8usize).map(move |y| (x, y)))
            .find(|&(x, y)| x * y == n)
            .unwrap_or((0, 0));
        if cx == 0 {
            continue; // n has no factorisation into sides <= 8 (e.g. 11)
        }
        let values: Vec<f64> = (0..n)
            .map(|k| {
                if k % 7 == 3 {
                    f64::NAN
                } else {
                    -0.05 + k as f64 / 60.0
                }
            })
            .collect();
        let f = ObservationFrame::from_values(
            1,
            n as u32,
            9,
            Cell::new(0, 0),
            cx as u8,
            cy as u8,
            &values,
        )
        .unwrap();
        for key in [None, Some(&KEY)] {
            let g = ObservationFrame::decode_verified(
                &encode(&f, key),
                Some(&KEY),
                Policy::AcceptUnsigned,
            )
            .unwrap();
            assert_eq!(g, f);
            for (v, got) in values.iter().zip(g.values()) {
                match got {
                    None => assert!(v.is_nan()),
                    Some(got) => assert!((got - v).abs() <= VALUE_STEP / 2.0),
                }
            }
        }
    }
}

// ---------------------------------------------------------------- corruption

#[test]
fn every_single_bit_flip_is_detected() {
    let f = paper_frame();
    for key in [None, Some(&KEY)] {
        let good = encode(&f, key);
        let mut rx = Receiver::new(Some(KEY), Policy::AcceptUnsigned, ALL_DRONES);
        for bit in 0..good.len() * 8 {
            let mut b = good.clone();
            b[bit / 8] ^= 1 << (bit % 8);
            assert!(
                ObservationFrame::decode(&b).is_err(),
                "bit {bit} undetected"
            );
            assert_eq!(
                ObservationFrame::decode_verified(&b, Some(&KEY), Policy::AcceptUnsigned),
                Err(WireError::BadCrc)
            );
            assert!(rx.receive(&b).is_err());
        }
        assert_eq!(rx.counters().bad_crc, good.len() as u32 * 8);
        assert_eq!(rx.counters().accepted, 0);
    }
}

#[test]
fn every_truncation_is_rejected() {
    let f = paper_frame();
    for key in [None, Some(&KEY)] {
        let good = encode(&f, key);
        for n in 0..good.len() {
            assert!(
                ObservationFrame::decode(&good[..n]).is_err(),
                "prefix {n} accepted"
            );
            assert!(ObservationFrame::decode_verified(
                &good[..n],
                Some(&KEY),
                Policy::AcceptUnsigned
            )
            .is_err());
        }
    }
    assert_eq!(ObservationFrame::decode(&[]), Err(WireError::Truncated));
}

#[test]
fn oversized_and_trailing_bytes_are_rejected() {
    let f = paper_frame();
    let good = encode(&f, None);
    // A byte after the CRC: the trailer no longer matches.
    let mut b = good.clone();
    b.push(0);
    assert_eq!(ObservationFrame::decode(&b), Err(WireError::BadCrc));
    // A byte between the pixels and the trailer, CRC fixed up.
    let mut b = good[..good.len() - CRC_LEN].to_vec();
    b.extend_from_slice(&[0, 0, 0, 0, 0]);
    fix_crc(&mut b);
    assert_eq!(ObservationFrame::decode(&b), Err(WireError::TrailingBytes));
    // The same in a signed frame, MAC fixed up by a key holder.
    let signed = encode(&f, Some(&KEY));
    let mut b = signed[..signed.len() - CRC_LEN - MAC_LEN].to_vec();
    b.extend_from_slice(&[0; 1 + MAC_LEN + CRC_LEN]);
    fix_mac_and_crc(&mut b, &KEY);
    assert_eq!(
        ObservationFrame::decode_verified(&b, Some(&KEY), Policy::RequireSigned),
        Err(WireError::TrailingBytes)
    );
    // Longer than any frame.
    let mut b = vec![0u8; MAX_FRAME_LEN + 1];
    b[0] = VERSION;
    fix_crc(&mut b);
    assert_eq!(ObservationFrame::decode(&b), Err(WireError::TooLong));
    assert_eq!(
        ObservationFrame::decode(&vec![0u8; 4096]),
        Err(WireError::TooLong)
    );
}

#[test]
fn non_canonical_varint_is_rejected() {
    let good = encode(&paper_frame(), None);
    // 50 as an over-long two-byte varint: 0xb2 0x00.
    let mut b = good[..field::PIXEL_LEN].to_vec();
    b.extend_from_slice(&[0xb2, 0x00]);
    b.extend_from_slice(&good[field::PIXEL_LEN + 1..]);
    fix_crc(&mut b);
    assert_eq!(ObservationFrame::decode(&b), Err(WireError::Malformed));
}

#[test]
fn header_checks() {
    let good = encode(&paper_frame(), None);
    let edit = |at: usize, v: u8| {
        let mut b = good.clone();
        b[at] = v;
        fix_crc(&mut b);
        ObservationFrame::decode(&b)
    };
    assert_eq!(edit(field::VERSION, 0), Err(WireError::UnknownVersion));
    assert_eq!(edit(field::VERSION, 1), Err(WireError::UnknownVersion)); // v1: no epoch
    assert_eq!(edit(field::VERSION, 3), Err(WireError::UnknownVersion));
    assert_eq!(edit(field::FLAGS, 0x02), Err(WireError::UnknownFlags));
    assert_eq!(edit(field::FLAGS, 0x80), Err(WireError::UnknownFlags));
    assert_eq!(
        edit(field::SENDER, MAX_DRONES as u8),
        Err(WireError::BadSender)
    );
    assert_eq!(edit(field::SENDER, 255), Err(WireError::BadSender));
    assert_eq!(edit(field::CELL_COL, 255), Err(WireError::BadCell));
    assert_eq!(edit(field::CELL_ROW, 255), Err(WireError::BadCell));
    assert_eq!(edit(field::CAM_X, 0), Err(WireError::BadShape));
    assert_eq!(edit(field::CAM_X, 9), Err(WireError::BadShape));
    assert_eq!(edit(field::CAM_Y, 4), Err(WireError::BadShape));
    assert_eq!(edit(field::PIXEL_LEN, 49), Err(WireError::TrailingBytes)); // odd
    assert_eq!(edit(field::PIXEL_LEN, 48), Err(WireError::TrailingBytes));
    assert_eq!(edit(field::PIXEL_LEN, 52), Err(WireError::Malformed)); // runs out
                                                                       // Flagged signed but unsigned-length: the "MAC" eats the pixels' tail.
    assert!(edit(field::FLAGS, 0x01).is_err());
}

#[test]
fn constructor_and_encoder_checks() {
    let c = Cell::new(0, 0);
    assert_eq!(
        ObservationFrame::new(16, 0, 0, c, 5, 5, &[0; 25]),
        Err(WireError::BadSender)
    );
    assert_eq!(
        ObservationFrame::new(0, 0, 0, Cell::new(255, 0), 5, 5, &[0; 25]),
        Err(WireError::BadCell)
    );
    assert_eq!(
        ObservationFrame::new(0, 0, 0, c, 5, 5, &[0; 24]),
        Err(WireError::BadShape)
    );
    assert_eq!(
        ObservationFrame::new(0, 0, 0, c, 9, 1, &[0; 9]),
        Err(WireError::BadShape)
    );
    assert_eq!(
        ObservationFrame::new(0, 0, 0, c, 0, 5, &[]),
        Err(WireError::BadShape)
    );
    assert_eq!(
        ObservationFrame::from_values(0, 0, 0, c, 8, 8, &[0.0; 65]),
        Err(WireError::BadShape)
    );
    let mut f = paper_frame();
    for n in 0..f.encoded_len(true) {
        let mut buf = vec![0u8; n];
        assert_eq!(
            f.encode_signed(&KEY, &mut buf),
            Err(WireError::BufferTooSmall)
        );
        if n < f.encoded_len(false) {
            assert_eq!(f.encode(&mut buf), Err(WireError::BufferTooSmall));
        }
    }
    f.sender = 200; // public field set out of range: refused, not sent
    assert_eq!(f.encode(&mut [0; MAX_FRAME_LEN]), Err(WireError::BadSender));
}

// ---------------------------------------------------------------- authentication

#[test]
fn forged_frames_are_rejected() {
    let f = paper_frame();
    let forged = encode(&f, Some(&OTHER_KEY));
    assert_eq!(
        ObservationFrame::decode_verified(&forged, Some(&KEY), Policy::RequireSigned),
        Err(WireError::BadMac)
    );
    assert_eq!(
        ObservationFrame::decode_verified(&forged, Some(&KEY), Policy::AcceptUnsigned),
        Err(WireError::BadMac)
    );
    // Edited by someone without the key, who fixes the CRC.
    let mut b = encode(&f, Some(&KEY));
    b[20] ^= 0x40;
    fix_crc(&mut b);
    assert_eq!(
        ObservationFrame::decode_verified(&b, Some(&KEY), Policy::RequireSigned),
        Err(WireError::BadMac)
    );
    // Every single-bit change of the MAC itself.
    let good = encode(&f, Some(&KEY));
    let at = good.len() - CRC_LEN - MAC_LEN;
    for bit in 0..MAC_LEN * 8 {
        let mut b = good.clone();
        b[at + bit / 8] ^= 1 << (bit % 8);
        fix_crc(&mut b);
        assert_eq!(
            ObservationFrame::decode_verified(&b, Some(&KEY), Policy::RequireSigned),
            Err(WireError::BadMac)
        );
    }
    // The structural decoder does not check MACs (documented).
    assert_eq!(ObservationFrame::decode(&forged), Ok(f));
}

#[test]
fn stripping_the_signature_does_not_help() {
    let signed = encode(&paper_frame(), Some(&KEY));
    let mut b = signed[..signed.len() - CRC_LEN - MAC_LEN].to_vec();
    b[field::FLAGS] = 0;
    b.extend_from_slice(&[0; CRC_LEN]);
    fix_crc(&mut b);
    assert_eq!(
        ObservationFrame::decode_verified(&b, Some(&KEY), Policy::RequireSigned),
        Err(WireError::Unsigned)
    );
}

#[test]
fn unsigned_needs_accept_unsigned() {
    let f = paper_frame();
    let unsigned = encode(&f, None);
    let signed = encode(&f, Some(&KEY));
    let dv = ObservationFrame::decode_verified;
    assert_eq!(
        dv(&unsigned, Some(&KEY), Policy::RequireSigned),
        Err(WireError::Unsigned)
    );
    assert_eq!(
        dv(&unsigned, None, Policy::RequireSigned),
        Err(WireError::Unsigned)
    );
    assert_eq!(
        dv(&unsigned, Some(&KEY), Policy::AcceptUnsigned),
        Ok(f.clone())
    );
    assert_eq!(dv(&unsigned, None, Policy::AcceptUnsigned), Ok(f.clone()));
    assert_eq!(
        dv(&signed, Some(&KEY), Policy::RequireSigned),
        Ok(f.clone())
    );
    assert_eq!(
        dv(&signed, None, Policy::AcceptUnsigned),
        Err(WireError::NoKey)
    );
    assert_eq!(
        dv(&signed, None, Policy::RequireSigned),
        Err(WireError::NoKey)
    );
    assert_eq!(Policy::default(), Policy::RequireSigned);
}

// ---------------------------------------------------------------- replay and receiver

fn frame_with(sender: u8, seq: u32) -> ObservationFrame {
    ObservationFrame::from_values(sender, seq, 0, Cell::new(1, 1), 5, 5, &[0.5; 25]).unwrap()
}

#[test]
fn replayed_frame_is_rejected() {
    let mut rx = Receiver::new(Some(KEY), Policy::RequireSigned, ALL_DRONES);
    let b = encode(&frame_with(3, 10), Some(&KEY));
    assert!(rx.receive(&b).is_ok());
    assert_eq!(rx.receive(&b), Err(WireError::Replayed));
    assert_eq!(rx.receive(&b), Err(WireError::Replayed));
    assert_eq!(rx.counters().accepted, 1);
    assert_eq!(rx.counters().replayed, 2);
    assert_eq!(rx.guard().highest(3), Some((0, 10)));
}

#[test]
fn reordering_within_the_window_is_accepted_once_each() {
    let mut rx = Receiver::new(Some(KEY), Policy::RequireSigned, ALL_DRONES);
    // 1000, then 64 frames just below it and above it, shuffled deterministically.
    let mut seqs: Vec<u32> = (937..1064).collect();
    let mut state = 12345u32;
    for i in (1..seqs.len()).rev() {
        state = state.wrapping_mul(1_103_515_245).wrapping_add(12_345);
        seqs.swap(i, (state as usize >> 8) % (i + 1));
    }
    let frames: Vec<Vec<u8>> = (0..1064u32)
        .map(|s| encode(&frame_with(5, s), Some(&KEY)))
        .collect();
    rx.receive(&frames[1000]).unwrap();
    let mut accepted = 1;
    let mut highest = 1000;
    for &s in &seqs {
        let r = rx.receive(&frames[s as usize]);
        if s == 1000 {
            assert_eq!(r, Err(WireError::Replayed));
        } else if highest >= 64 + s {
            assert_eq!(r, Err(WireError::TooOld), "seq {s} highest {highest}");
        } else {
            assert!(r.is_ok(), "seq {s} highest {highest}: {r:?}");
            accepted += 1;
            highest = highest.max(s);
        }
    }
    assert_eq!(rx.counters().accepted, accepted);
    // Second pass: nothing is accepted again.
    for &s in &seqs {
        assert!(rx.receive(&frames[s as usize]).is_err());
    }
    assert_eq!(rx.counters().accepted, accepted);
    // A plain in-window reorder: 2000, 1990, 1999, 1950, 1937 all accepted once.
    for s in [2000u32, 1990, 1999, 1950, 1937] {
        assert_eq!(
            rx.receive(&encode(&frame_with(6, s), Some(&KEY)))
                .map(|f| f.seq),
            Ok(s)
        );
    }
    for s in [2000u32, 1990, 1999, 1950, 1937] {
        assert_eq!(
            rx.receive(&encode(&frame_with(6, s), Some(&KEY))),
            Err(WireError::Replayed)
        );
    }
    assert_eq!(
        rx.receive(&encode(&frame_with(6, 1936), Some(&KEY))),
        Err(WireError::TooOld)
    );
}

#[test]
fn guard_windows_are_per_sender() {
    let mut g = ReplayGuard::new();
    for s in 0..MAX_DRONES as u8 {
        assert_eq!(g.check_and_record(s, 0, 5), Ok(()));
    }
    for s in 0..MAX_DRONES as u8 {
        assert_eq!(g.check_and_record(s, 0, 5), Err(WireError::Replayed));
    }
    assert_eq!(
        g.check_and_record(MAX_DRONES as u8, 0, 5),
        Err(WireError::UnknownSender)
    );
    assert_eq!(g.check_and_record(255, 0, 5), Err(WireError::UnknownSender));
    // A jump of more than the window clears it.
    assert_eq!(g.check_and_record(0, 0, u32::MAX), Ok(()));
    assert_eq!(g.check_and_record(0, 0, u32::MAX - 63), Ok(()));
    assert_eq!(
        g.check_and_record(0, 0, u32::MAX - 64),
        Err(WireError::TooOld)
    );
}

#[test]
fn unknown_sender_is_rejected() {
    // Drone 0's receiver: team is drones 0..=3 without itself.
    let mut rx = Receiver::new(Some(KEY), Policy::RequireSigned, 0b1110);
    assert_eq!(
        rx.receive(&encode(&frame_with(4, 1), Some(&KEY))),
        Err(WireError::UnknownSender)
    );
    assert_eq!(
        rx.receive(&encode(&frame_with(0, 1), Some(&KEY))),
        Err(WireError::UnknownSender)
    );
    assert!(rx.receive(&encode(&frame_with(1, 1), Some(&KEY))).is_ok());
    assert_eq!(rx.counters().unknown_sender, 2);
    // A rejected sender's seq was not recorded.
    assert_eq!(rx.guard().highest(4), None);
    assert_eq!(
        Receiver::new(None, Policy::AcceptUnsigned, u32::MAX).team(),
        ALL_DRONES
    );
}

#[test]
fn camera_mismatch_is_rejected() {
    let mut rx = Receiver::new(Some(KEY), Policy::RequireSigned, ALL_DRONES).expect_camera(5, 5);
    let other = ObservationFrame::new(1, 1, 0, Cell::new(0, 0), 4, 4, &[0; 16]).unwrap();
    assert_eq!(
        rx.receive(&encode(&other, Some(&KEY))),
        Err(WireError::CameraMismatch)
    );
    assert_eq!(rx.counters().wrong_camera, 1);
    assert!(rx.receive(&encode(&frame_with(1, 1), Some(&KEY))).is_ok());
}

#[test]
fn receiver_counts_every_drop() {
    let mut rx = Receiver::new(Some(KEY), Policy::RequireSigned, 0b0110);
    let good = encode(&frame_with(1, 1), Some(&KEY));
    let mut corrupt = good.clone();
    corrupt[30] ^= 1;
    let mut version = encode(&frame_with(1, 2), Some(&KEY));
    version[0] = 9;
    fix_crc(&mut version);
    let inputs: Vec<Vec<u8>> = vec![
        good.clone(),                                       // accepted
        good.clone(),                                       // replayed
        corrupt,                                            // bad_crc
        version,                                            // bad_version
        vec![1, 2, 3],                                      // malformed (truncated)
        encode(&frame_with(1, 3), None),                    // unsigned
        encode(&frame_with(1, 4), Some(&OTHER_KEY)),        // bad_mac
        encode(&frame_with(3, 1), Some(&KEY)),              // unknown_sender
        encode(&frame_with(2, 100), Some(&KEY)),            // accepted
        encode(&frame_with(2, 36), Some(&KEY)),             // too_old
        encode(&frame_with(2, 0).with_boot(1), Some(&KEY)), // accepted: rebooted
        encode(&frame_with(2, 101), Some(&KEY)),            // old_boot
    ];
    for b in &inputs {
        let _ = rx.receive(b);
    }
    let c = *rx.counters();
    assert_eq!(
        c,
        RxCounters {
            accepted: 3,
            bad_crc: 1,
            bad_version: 1,
            malformed: 1,
            unsigned: 1,
            unverifiable: 0,
            bad_mac: 1,
            unknown_sender: 1,
            replayed: 1,
            too_old: 1,
            old_boot: 1,
            wrong_camera: 0,
        }
    );
    assert_eq!(c.dropped() + c.accepted, inputs.len() as u32);
    let mut keyless = Receiver::new(None, Policy::AcceptUnsigned, ALL_DRONES);
    assert_eq!(keyless.receive(&good), Err(WireError::NoKey));
    assert_eq!(keyless.counters().unverifiable, 1);
    rx.reset_counters();
    assert_eq!(*rx.counters(), RxCounters::default());
}

#[test]
fn rebooted_sender_can_be_forgotten() {
    let mut rx = Receiver::new(Some(KEY), Policy::RequireSigned, ALL_DRONES);
    rx.receive(&encode(&frame_with(1, 500), Some(&KEY)))
        .unwrap();
    let restarted = encode(&frame_with(1, 0), Some(&KEY));
    assert_eq!(rx.receive(&restarted), Err(WireError::TooOld));
    rx.guard_mut().forget(1);
    assert!(rx.receive(&restarted).is_ok());
}

/// A sender that rebooted and restarted its `seq` in a new boot epoch: its new frames
/// are accepted, and a replay of any frame from before the reboot is rejected, at the
/// highest seq or below it, inside the old window or past it.
#[test]
fn rebooted_sender_is_accepted_in_its_new_epoch_and_its_old_frames_are_not() {
    let mut rx = Receiver::new(Some(KEY), Policy::RequireSigned, ALL_DRONES);
    let before: Vec<Vec<u8>> = (0..40)
        .map(|seq| encode(&frame_with(1, seq), Some(&KEY)))
        .collect();
    for b in &before {
        rx.receive(b).unwrap();
    }
    // Reboot without a journal: seq starts again at 0, in epoch 1.
    for seq in 0..5 {
        let after = encode(&frame_with(1, seq).with_boot(1), Some(&KEY));
        assert!(rx.receive(&after).is_ok(), "seq {seq} of epoch 1");
        assert_eq!(rx.receive(&after), Err(WireError::Replayed));
    }
    for b in &before {
        assert_eq!(rx.receive(b), Err(WireError::OldBoot));
    }
    // A seq beyond all the old ones, in the old epoch, is as stale.
    let late = encode(&frame_with(1, 10_000), Some(&KEY));
    assert_eq!(rx.receive(&late), Err(WireError::OldBoot));
    assert_eq!(rx.guard().highest(1), Some((1, 4)));
    assert_eq!(rx.counters().old_boot, 41);
}

/// A forger without the key who sets a higher epoch (re-CRCed, old MAC or garbage MAC)
/// is dropped at the MAC, before the window: the sender's real frames still pass.
#[test]
fn forged_epoch_cannot_push_the_window() {
    let mut rx = Receiver::new(Some(KEY), Policy::RequireSigned, ALL_DRONES);
    rx.receive(&encode(&frame_with(1, 7), Some(&KEY))).unwrap();
    let mut forged = encode(&frame_with(1, 8), Some(&KEY));
    forged[field::BOOT.start] = 0xff;
    forged[field::BOOT.start + 1] = 0xff;
    fix_crc(&mut forged);
    assert_eq!(rx.receive(&forged), Err(WireError::BadMac));
    let mut other = encode(&frame_with(1, 8).with_boot(u16::MAX), Some(&OTHER_KEY));
    fix_crc(&mut other);
    assert_eq!(rx.receive(&other), Err(WireError::BadMac));
    assert_eq!(rx.guard().highest(1), Some((0, 7)));
    assert!(rx.receive(&encode(&frame_with(1, 8), Some(&KEY))).is_ok());
    // A key holder can, of course (one shared team key): the documented limit.
    let mut holder = encode(&frame_with(1, 9), Some(&KEY));
    holder[field::BOOT.start] = 5;
    fix_mac_and_crc(&mut holder, &KEY);
    assert!(rx.receive(&holder).is_ok());
}

#[test]
fn state_sizes_are_documented() {
    assert_eq!(std::mem::size_of::<ReplayGuard>(), 224);
    assert_eq!(std::mem::size_of::<RxCounters>(), 48);
    assert_eq!(std::mem::size_of::<Receiver>(), RECEIVER_BYTES);
}

/// `Receiver`: key 33 + policy 1 + camera 3 + team 4 + counters 48 + guard 224, padded.
const RECEIVER_BYTES: usize = 320;

#[test]
fn errors_display_and_key_debug_hides_bytes() {
    assert_eq!(WireError::BadMac.to_string(), "MAC mismatch");
    assert_eq!(format!("{KEY:?}"), "MissionKey(..)");
    let json = serde_json::to_string(&paper_frame().cell).unwrap();
    assert_eq!(json, r#"{"col":4,"row":1}"#);
}

/// The fuzzers' committed seed frames (`fuzz/make_frame_seeds.py`, an encoder apart
/// from qipp's) decode as the frames they say they are, so the campaigns start from
/// frames that reach past the version and CRC checks.
#[test]
fn fuzz_seed_frames_are_valid_version_2_frames() {
    let seed = |name: &str| {
        let path = format!(
            "{}/../fuzz/corpus/frame_decode/{name}",
            env!("CARGO_MANIFEST_DIR")
        );
        std::fs::read(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
    };
    assert_eq!(hex(&seed("seed-paper-unsigned")), golden("unsigned"));
    assert_eq!(hex(&seed("seed-paper-signed")), golden("signed"));
    let f = ObservationFrame::decode(&seed("seed-max-signed")).unwrap();
    assert_eq!(
        (f.sender, f.boot, f.seq, f.pixels().len()),
        (15, u16::MAX, u32::MAX, 64)
    );
    let mut rx = Receiver::new(Some(KEY), Policy::RequireSigned, 0b10);
    let before = rx.receive(&seed("seed-teammate-boot0")).unwrap();
    let after = rx.receive(&seed("seed-teammate-boot1")).unwrap();
    assert_eq!((before.boot, after.boot, after.seq), (0, 1, 0));
    assert_eq!(
        rx.receive(&seed("seed-teammate-boot0")),
        Err(WireError::OldBoot)
    );
}
