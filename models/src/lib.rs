//! tch networks and learners.

/// Pins libtorch to one intra-op thread: on two cores the default makes small ops 5-10x slower.
pub fn init_torch_threads() {
    tch::set_num_threads(1);
}
