//! Pinned fingerprints of 500 random-play steps per map (`iie_combat::bench::trajectory_hash`).
//! A change here must be deliberate: say which maps changed and why in the commit.
//!
//! Last update: the medivac fixes (a unit killed in a tick is no longer healed back; 12.6 hp/s
//! and 0.7875 energy/s) changed the dynamics of MMM, MMM2, terran_5v5 and terran_10v11; a live
//! unit below 1 hp now shows 1 hp in observations and state (the encoder reads less as a
//! kill), which changed the features, not the battles, of 3s5z, 3s_vs_3z, bane_vs_bane,
//! zerg_5v5 and zerg_10v11. Every other map is bit for bit what it was.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

const PINNED: &[(&str, u64, u64)] = &[
    ("3m", 0x3cf4250d057da99f, 20),
    ("8m", 0x196523bca7c69fe5, 18),
    ("25m", 0xfdd083667376520d, 13),
    ("5m_vs_6m", 0xaa5f5f393178db65, 25),
    ("8m_vs_9m", 0xcd90014766078c43, 17),
    ("10m_vs_11m", 0x9c3394d879bda48c, 12),
    ("27m_vs_30m", 0x15221985c8534115, 9),
    ("MMM", 0x311c7d4ebd9497fc, 10),
    ("MMM2", 0x21939a5605182bae, 9),
    ("2s3z", 0x95d1279cf352f17d, 12),
    ("3s5z", 0x0d73091fd1375be4, 7),
    ("3s5z_vs_3s6z", 0xeaedd9aec5fd8e2b, 8),
    ("3s_vs_3z", 0xfb1bb82be38f0b9b, 10),
    ("3s_vs_4z", 0x970e0ce3f9d87c49, 8),
    ("3s_vs_5z", 0x4c4a3c79c978a402, 12),
    ("2m_vs_1z", 0xa44cb1ba6f30d534, 12),
    ("6h_vs_8z", 0x2476b5ff5ced18cd, 11),
    ("corridor", 0xb973ebb88cef9984, 17),
    ("2c_vs_64zg", 0x9b12bf8b5741dc09, 6),
    ("2s_vs_1sc", 0x29c4142471bc9878, 1),
    ("bane_vs_bane", 0x3a3149f315c9df13, 13),
    ("so_many_baneling", 0xe4dede0bc2cfb39c, 36),
    ("protoss_5v5", 0x5dee8eea963359c3, 11),
    ("terran_5v5", 0x2ce2420732fb01f1, 20),
    ("zerg_5v5", 0x46e8b14a5def1e53, 12),
    ("protoss_10v11", 0x6fd1a5dc89c0f72b, 13),
    ("terran_10v11", 0xeb326f65185b6b28, 18),
    ("zerg_10v11", 0x709f255ce9f017f7, 14),
];

#[test]
fn random_play_trajectories_match_the_pinned_fingerprints() {
    let mut changed = Vec::new();
    for &(map, hash, episodes) in PINNED {
        let got = iie_combat::bench::trajectory_hash(map, 500).unwrap();
        if got != (hash, episodes) {
            changed.push(format!("{map}: {:016x} episodes {}", got.0, got.1));
        }
    }
    assert!(
        changed.is_empty(),
        "trajectories changed:\n{}",
        changed.join("\n")
    );
    assert_eq!(
        PINNED.len(),
        iie_combat::map_names().len(),
        "every map is pinned"
    );
}
