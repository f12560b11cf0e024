//! Which step of an IIE episode its returning method returned to (`iie returned`).

use iie_framework::iie::IieEpisode;

use crate::episode_source::{Fallback, Returned};

/// The returned part of `played`, or why there is none: it started at s0 (the fallback's
/// kind), or a GC-policy walk used up the episode (`terminal`, as a prefix whose last state is
/// terminal is for the methods that `reset_to`).
pub(crate) fn returned(played: IieEpisode) -> Result<Returned, Fallback> {
    if !played.from_imagination {
        return Err(played.fallback.map_or(
            Fallback {
                kind: "unrecorded",
                detail: String::new(),
            },
            |r| Fallback {
                kind: r.kind(),
                detail: format!("{r:?}"),
            },
        ));
    }
    let start = if played.walked > 0 {
        // A walk's steps are real: it returned where the exploring policy took over.
        if played.walked >= played.episode.len() {
            return Err(Fallback {
                kind: "terminal",
                detail: format!("the walk ended the episode after {} steps", played.walked),
            });
        }
        played.walked
    } else {
        // An imagined or restored prefix ends where its marked steps do; a proposed state
        // (no path) is step 0.
        played.episode.imagined.iter().take_while(|&&i| i).count()
    };
    Ok(Returned {
        episode: played.episode,
        start,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use iie_framework::episode::{Episode, EpisodeShape};
    use iie_framework::iie::FallbackReason;

    /// An episode of `imagined.len()` steps; state t is `[t]`.
    fn episode(imagined: &[bool]) -> Episode {
        let shape = EpisodeShape {
            n_agents: 1,
            obs_dim: 1,
            state_dim: 1,
            n_actions: 2,
            max_len: 8,
        };
        let mut e = Episode::new(shape, &[0.0], &[0.0], &[true, true]);
        for (t, &im) in imagined.iter().enumerate() {
            let s = (t + 1) as f32;
            e.push(&[0], 1.0, false, im, &[0.0], &[s], &[true, true]);
        }
        e
    }

    fn played(imagined: &[bool], walked: usize, fallback: Option<FallbackReason>) -> IieEpisode {
        IieEpisode {
            episode: episode(imagined),
            from_imagination: fallback.is_none(),
            fallback,
            walked,
        }
    }

    #[test]
    fn a_prefix_returns_where_it_ends_a_state_at_0_and_a_walk_where_it_stops() {
        let prefix = returned(played(&[true, true, false, false], 0, None)).expect("returned");
        assert_eq!((prefix.start, prefix.state()), (2, &[2.0][..]));
        assert_eq!(prefix.explored_return(), 2.0);
        let state = returned(played(&[false, false], 0, None)).expect("returned");
        assert_eq!(state.start, 0);
        let walk = returned(played(&[false; 5], 3, None)).expect("returned");
        assert_eq!((walk.start, walk.explored_return()), (3, 2.0));
    }

    #[test]
    fn a_walk_that_ends_the_episode_and_a_fallback_are_not_returns() {
        let err = returned(played(&[false; 4], 4, None)).expect_err("terminal");
        assert_eq!(err.kind, "terminal");
        let err = returned(played(
            &[false; 3],
            0,
            Some(FallbackReason::TooFar { rms: 2.0 }),
        ))
        .expect_err("fell back");
        assert_eq!(err.kind, "too_far");
        assert!(err.detail.contains("2.0"), "{}", err.detail);
    }
}
