//! The bench's rows: names, units and sane values (no speed is asserted here; speed targets
//! live in the bench itself).

#![allow(clippy::unwrap_used)]

#[test]
fn bench_rows_have_the_documented_metrics() {
    let rows = iie_pettingzoo::bench_rows(true).unwrap();
    let metrics: Vec<&str> = rows.iter().map(|r| r.metric.as_str()).collect();
    assert_eq!(
        metrics,
        [
            "bridge_steps_per_s",
            "plain_python_steps_per_s",
            "overhead_us",
            "overhead_cpu_us",
            "round_trip_us"
        ]
    );
    for r in &rows {
        assert_eq!(
            (r.bench.as_str(), r.case.as_str()),
            ("pettingzoo", "simple_spread_v3/N3")
        );
        assert!(r.value.is_finite(), "{r:?}");
    }
    assert!(rows[0].value > 0.0 && rows[1].value > 0.0 && rows[4].value > 0.0);
    let json = rows[2].to_json();
    assert!(
        json.contains(r#""metric":"overhead_us""#) && json.contains(r#""unit":"us""#),
        "{json}"
    );
}
