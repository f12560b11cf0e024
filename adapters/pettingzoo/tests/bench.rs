//! The bench's rows: names, units and sane values (no speed is asserted here; speed targets
//! live in the bench itself).

#![allow(clippy::unwrap_used)]

#[test]
fn bench_rows_have_the_documented_metrics() {
    let rows = iie_pettingzoo::bench_rows(true).unwrap();
    let metrics: Vec<&str> = rows.iter().map(|r| r.metric.as_str()).collect();
    let per_case = [
        "bridge_steps_per_s",
        "plain_python_steps_per_s",
        "overhead_us",
        "overhead_p25_us",
        "overhead_p75_us",
        "overhead_cpu_us",
        "round_trip_us",
    ];
    // the spin case is skipped where the process has one CPU
    let cpus = rustix::thread::sched_getaffinity(None).unwrap().count();
    let cases_run = if cpus >= 2 { 3 } else { 2 };
    assert_eq!(metrics, per_case.repeat(cases_run));
    let cases = [
        "simple_spread_v3/N3",
        "simple_spread_v3/N3/not_colocated",
        "simple_spread_v3/N3/spin",
    ];
    for (i, r) in rows.iter().enumerate() {
        let case = cases[i / per_case.len()];
        assert_eq!((r.bench.as_str(), r.case.as_str()), ("pettingzoo", case));
        assert!(r.value.is_finite(), "{r:?}");
    }
    for case in rows.chunks(per_case.len()) {
        assert!(case[0].value > 0.0 && case[1].value > 0.0 && case[6].value > 0.0);
        // the quartiles bracket the median
        assert!(
            case[3].value <= case[2].value && case[2].value <= case[4].value,
            "{case:?}"
        );
    }
    let json = rows[2].to_json();
    assert!(
        json.contains(r#""metric":"overhead_us""#) && json.contains(r#""unit":"us""#),
        "{json}"
    );
}
