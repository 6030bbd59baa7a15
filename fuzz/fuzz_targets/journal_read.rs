//! Any bytes as a study's `journal.csv`: reading never panics, keeps every line that
//! reads as a mission (each key once) and sets the others aside by line number; the
//! journal it keeps reads back to the same missions with nothing set aside, and a
//! mission added to it is there on the next read: after any power cut or bad byte the
//! study's journal goes on.
//!
//! Run: `bash fuzz/run.sh` (every target), or the `journal_read` binary it builds.
//! Seeds: `corpus/journal_read/seed-*` (a whole journal, one torn, one with a byte that
//! is not UTF-8).
#![no_main]

use libfuzzer_sys::fuzz_target;
use qipp_sim::journal;
use qipp_sim::quantile_set::NamedQuantiles;
use qipp_sim::study::{Key, Outcome, SettingValue};

fuzz_target!(|data: &[u8]| {
    let columns = vec!["robots".to_string(), "budget".to_string()];
    let j = journal::parse(data, &columns);
    let lines = data.split(|&b| b == b'\n').count();
    assert!(j.bad.iter().all(|(n, _)| (1..=lines).contains(n)));
    assert!(j.rows >= j.done.len());
    assert!(j.kept.is_empty() || j.kept.ends_with(b"\n"));
    let again = journal::parse(&j.kept, &columns);
    assert!(again.bad.is_empty());
    assert_eq!(again.rows, j.done.len());
    assert_eq!(again.done.len(), j.done.len());
    for (k, o) in &j.done {
        let a = &again.done[k];
        assert_eq!(a.rmse.to_bits(), o.rmse.to_bits());
        assert_eq!(a.measurements, o.measurements);
    }
    // The journal goes on: a new mission is kept after whatever was there.
    let key = Key {
        dataset: "synthetic-A".into(),
        quantiles: NamedQuantiles::parse("quartiles").expect("a named set"),
        settings: vec![
            ("robots".into(), SettingValue("4".into())),
            ("budget".into(), SettingValue("15".into())),
        ],
        seed: u64::MAX,
    };
    let outcome = Outcome {
        rmse: 0.125,
        measurements: 3000,
        gp_rmse: 0.25,
        plan_ms_median: 1.5,
        estimates: qipp_sim::estimates::Columns([0.5; qipp_sim::estimates::Columns::LEN]),
    };
    let mut more = again;
    more.add(&key, &outcome);
    let last = journal::parse(&more.kept, &columns);
    assert!(last.bad.is_empty());
    assert_eq!(last.done[&key].rmse, 0.125);
});
