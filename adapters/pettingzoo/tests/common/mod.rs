//! Shared by the integration tests.
#![allow(dead_code)]

use iie_pettingzoo::PettingZooConfig;

pub fn fault_env(fault: &str, at_step: i64) -> PettingZooConfig {
    let mut c = PettingZooConfig::new("iie_fault_env")
        .kwarg("fault", fault)
        .kwarg("at_step", at_step);
    c.sys_path = vec![concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python").into()];
    c.timeout_s = 5.0;
    c
}

pub fn simple_spread() -> PettingZooConfig {
    PettingZooConfig::new("mpe2.simple_spread_v3").kwarg("N", 3)
}

/// Whether a process with this id still exists (a zombie counts: it was not reaped).
pub fn process_exists(pid: u32) -> bool {
    std::path::Path::new(&format!("/proc/{pid}")).exists()
}

/// `config` with both sides polling for `spin_us` (which needs `colocate = false`).
pub fn polling(config: PettingZooConfig, spin_us: u32) -> PettingZooConfig {
    PettingZooConfig {
        colocate: false,
        spin_us,
        ..config
    }
}
