//! A custom encoder for rendezvous: its reset targets carry cell indices, not the normalised state.
//!
//! `LayoutEncoder` is enough when a reset needs nothing but the projected state vector. Write your
//! own `StateResetEncoder` when the env's reset wants its own encoding, or when a state has
//! invariants the layout cannot express. This one does both: `ResetTarget::values` are cell
//! indices (what `reset_to` consumes directly), and a state where every agent already stands on
//! one cell, which the env would never show before a step, is refused as inconsistent.

// ANCHOR: cells_encoder
use iie_framework::prelude::*;

/// Turns any state vector into cell indices, and back.
#[derive(Debug, Clone)]
pub struct CellEncoder {
    layout: StateLayout,
    cells: usize,
}

impl CellEncoder {
    /// `layout`: one `Discrete` feature per agent on `cells` levels (as `Rendezvous::new` builds).
    pub fn new(layout: StateLayout, cells: usize) -> Self {
        Self { layout, cells }
    }
}

impl StateResetEncoder for CellEncoder {
    fn decode(&self, state: &[f32]) -> Result<Decoded, DecodeError> {
        // The layout does the generic part: length, NaN, clamping, snapping to the cell grid.
        let (projected, report) = project_to_layout(&self.layout, state)?;
        let last = (self.cells - 1) as f32;
        let cells: Vec<f32> = projected.iter().map(|v| (v * last).round()).collect();
        if cells.len() > 1 && cells.iter().all(|&c| c == cells[0]) {
            return Err(DecodeError::Inconsistent {
                reason: "all agents on one cell: the episode would already be over".into(),
            });
        }
        Ok(Decoded {
            target: ResetTarget {
                timestep: 0,
                values: cells,
            },
            report,
        })
    }

    fn encode(&self, target: &ResetTarget) -> Vec<f32> {
        let last = (self.cells - 1) as f32;
        target.values.iter().map(|c| c / last).collect()
    }
}
// ANCHOR_END: cells_encoder

#[cfg(test)]
mod tests {
    use super::*;

    fn encoder() -> CellEncoder {
        let cell = FeatureKind::Discrete {
            low: 0.0,
            high: 1.0,
            levels: 5,
        };
        let layout =
            StateLayout::new()
                .with("agent[0].cell", 1, cell)
                .with("agent[1].cell", 1, cell);
        CellEncoder::new(layout, 5)
    }

    #[test]
    fn targets_are_cell_indices_and_decoding_is_a_projection() {
        let e = encoder();
        let first = e.decode(&[0.26, 9.0]).expect("decodes");
        assert_eq!(first.target.values, vec![1.0, 4.0]);
        assert_eq!(first.report.clamped, 1);
        // The encoder's law: decode(encode(decode(x))) == decode(x).
        let again = e.decode(&e.encode(&first.target)).expect("decodes");
        assert_eq!(again.target, first.target);
        assert_eq!(again.report.distance, 0.0);
    }

    #[test]
    fn bad_states_are_errors_not_panics() {
        let e = encoder();
        assert!(matches!(
            e.decode(&[0.5]),
            Err(DecodeError::WrongLength { .. })
        ));
        assert!(matches!(
            e.decode(&[f32::NAN, 0.0]),
            Err(DecodeError::NotANumber { index: 0, .. })
        ));
        assert!(matches!(
            e.decode(&[0.5, 0.5]),
            Err(DecodeError::Inconsistent { .. })
        ));
        assert!(e.decode(&[f32::NEG_INFINITY, f32::INFINITY]).is_ok());
    }
}
