use super::*;
use tch::Device;

fn quadratic(n: i64) -> (nn::VarStore, Tensor) {
    let vs = nn::VarStore::new(Device::Cpu);
    let w = vs.root().var("w", &[n], nn::Init::Const(1.0));
    (vs, w)
}

fn adamw(weight_decay: f64) -> Rule {
    match Rule::ADAM {
        Rule::Adam {
            beta1, beta2, eps, ..
        } => Rule::Adam {
            beta1,
            beta2,
            eps,
            weight_decay,
        },
        other => other,
    }
}

#[test]
fn adamw_first_step_moves_each_weight_by_lr_and_decays_it() {
    let (vs, w) = quadratic(3);
    let mut opt = Optimizer::new(&vs, Params::InCreationOrder, adamw(0.1), 0.01);
    let loss = (&w * &w).sum(Kind::Float);
    opt.backward_step(&loss, None);
    // torch AdamW step 1: w * (1 - lr wd) - lr * sign(g)
    let expected = 1.0 * (1.0 - 0.01 * 0.1) - 0.01;
    let got = w.double_value(&[0]);
    assert!((got - expected).abs() < 1e-6, "{got} vs {expected}");
}

#[test]
fn rmsprop_first_step_matches_torch() {
    let (vs, w) = quadratic(1);
    let rule = Rule::Rmsprop {
        alpha: 0.99,
        eps: 1e-5,
    };
    let mut opt = Optimizer::new(&vs, Params::ByName, rule, 0.1);
    opt.backward_step(&(&w * &w).sum(Kind::Float), None);
    // g = 2; m = 0.01 g^2 = 0.04; w = 1 - 0.1 g / (sqrt(m) + eps)
    let expected = 1.0 - 0.1 * 2.0 / (0.04f64.sqrt() + 1e-5);
    let got = w.double_value(&[0]);
    assert!((got - expected).abs() < 1e-5, "{got} vs {expected}");
}

#[test]
fn clipping_scales_the_global_norm_down_to_max() {
    let (vs, w) = quadratic(4);
    let mut opt = Optimizer::new(&vs, Params::ByName, Rule::ADAM, 0.1);
    opt.zero_grad();
    (&w * &w * 10.0).sum(Kind::Float).backward();
    let before = opt.clip_grad_norm(1.0);
    assert!((before - 40.0).abs() < 1e-4, "norm of 4 x 20 = {before}");
    let after = w.grad().square().sum(Kind::Double).sqrt().double_value(&[]);
    assert!((after - 1.0).abs() < 1e-4, "{after}");
}

#[test]
fn saved_state_restores_the_same_trajectory_for_every_rule() {
    crate::init_torch_threads(); // process-global: see `init_torch_threads`
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("opt.ot");
    let run = |opt: &mut Optimizer, w: &Tensor, steps: usize| {
        for _ in 0..steps {
            let loss = (w * w * Tensor::from_slice(&[1.0f32, 2.0, 3.0])).sum(Kind::Float);
            opt.backward_step(&loss, Some(1.0));
        }
    };
    let rmsprop = Rule::Rmsprop {
        alpha: 0.99,
        eps: 1e-5,
    };
    for rule in [rmsprop, Rule::ADAM, adamw(0.01)] {
        let (vs, w) = quadratic(3);
        let mut opt = Optimizer::new(&vs, Params::ByName, rule, 0.05);
        run(&mut opt, &w, 3);
        opt.save(&path).expect("save");
        let (vs2, w2) = quadratic(3);
        tch::no_grad(|| w2.shallow_clone().copy_(&w));
        let mut opt2 = Optimizer::new(&vs2, Params::ByName, rule, 0.05);
        opt2.load(&path).expect("load");
        assert_eq!(opt2.steps(), 3);
        run(&mut opt, &w, 4);
        run(&mut opt2, &w2, 4);
        assert_eq!(
            Vec::<f32>::try_from(&w).ok(),
            Vec::<f32>::try_from(&w2).ok(),
            "{rule:?}"
        );
    }
}

#[test]
fn a_state_file_of_another_model_is_refused_and_changes_nothing() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("opt.ot");
    let (vs, w) = quadratic(3);
    let mut opt = Optimizer::new(&vs, Params::ByName, Rule::ADAM, 0.05);
    opt.backward_step(&(&w * &w).sum(Kind::Float), None);
    opt.save(&path).expect("save");
    let (vs4, _) = quadratic(4);
    let mut other = Optimizer::new(&vs4, Params::ByName, Rule::ADAM, 0.05);
    let err = other.load(&path).expect_err("shape mismatch is refused");
    assert!(err.to_string().contains("shape"), "{err}");
    assert_eq!(other.steps(), 0);
    let two = nn::VarStore::new(Device::Cpu);
    let _a = two.root().var("a", &[3], nn::Init::Const(1.0));
    let _b = two.root().var("b", &[3], nn::Init::Const(1.0));
    let err = Optimizer::new(&two, Params::ByName, Rule::ADAM, 0.05)
        .load(&path)
        .expect_err("entry count mismatch is refused");
    assert!(err.to_string().contains("entries"), "{err}");
}

#[test]
fn a_state_file_with_a_bad_step_or_non_finite_moments_is_refused() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("opt.ot");
    let (vs, _) = quadratic(3);
    let mut opt = Optimizer::new(&vs, Params::ByName, Rule::ADAM, 0.05);
    let zeros = || Tensor::zeros([3], (Kind::Float, Device::Cpu));
    let cases = [
        (Tensor::from_slice(&[1i64, 2]), zeros(), "not a scalar"),
        (Tensor::from(-4i64), zeros(), "`step` is -4"),
        (Tensor::from(2i64), zeros() / 0.0, "non-finite"),
    ];
    for (step, m, want) in cases {
        let named = [("step", step), ("m0", m), ("v0", zeros())];
        Tensor::save_multi(&named, &path).expect("save");
        let err = opt.load(&path).expect_err(want).to_string();
        assert!(err.contains(want), "{err}");
        assert_eq!(opt.steps(), 0, "nothing changed");
    }
}
