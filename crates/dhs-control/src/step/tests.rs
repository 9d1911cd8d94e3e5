//! Tests of the step-wise interface: a controller stopped at any sample, written to JSON and
//! restored into a fresh controller continues the day (to the QP tolerance) (every observer, with
//! measurement noise); a state of another model or a damaged one is refused; a user's policy
//! runs through `run_day_with`.

use dhs_graph::Network;

use crate::tests::{TINY, short_day, tiny_day, tiny_model};
use crate::*;

/// Delegates to an NMPC controller and, at the end of the samples in `restart_after`,
/// replaces it with a fresh controller restored from its state's JSON text: a restart.
struct Restarting<'a> {
    inner: NmpcController<'a>,
    model: &'a ControlModel,
    sc: &'a Scenario,
    restart_after: Vec<usize>,
    restarts: usize,
}

impl StepPolicy for Restarting<'_> {
    fn name(&self) -> &str {
        "restarting"
    }

    fn horizon_steps(&self) -> usize {
        self.inner.horizon_steps()
    }

    fn decide(&mut self, input: &StepInput<'_>) -> Result<Decision, ControlError> {
        self.inner.decide(input)
    }

    fn observe(&mut self, obs: &Observation<'_>) -> Result<(), ControlError> {
        self.inner.observe(obs)?;
        if obs.sample.is_some_and(|k| self.restart_after.contains(&k)) {
            let text = serde_json::to_string(&self.inner.save_state()).expect("state json");
            let state: ControllerState = serde_json::from_str(&text).expect("state reads back");
            let mut fresh = NmpcController::new(self.model, self.sc, &[1, 2])?;
            fresh.restore_state(&state)?;
            self.inner = fresh;
            self.restarts += 1;
        }
        Ok(())
    }
}

/// How far a restarted day may drift from the uninterrupted one, K. A restored controller
/// rebuilds clarabel's solver object, whose equilibration (fixed when it is built and reused
/// by every in-place update) then comes from another QP's data: the solutions agree to the
/// QP tolerance, not to the bit.
const RESTART_TOL_K: f64 = 1e-6;

/// The day with restarts after samples 0, 3, 4 and 8 (the state through JSON into a fresh
/// controller) against the uninterrupted day, with every observer and measurement noise.
#[test]
fn a_restored_controller_continues_the_day() {
    let model = tiny_model();
    let net = Network::from_toml_str(TINY).expect("tiny network");
    let profile = tiny_day(|h| if h < 1 { 40.0 } else { 200.0 }, 0.7, 0.8);
    let base = short_day(10, 6)
        .replacen("temperature_std_k = 0.0", "temperature_std_k = 0.3", 1)
        .replacen("flow_std_kg_s = 0.0", "flow_std_kg_s = 0.02", 1);
    let adaptive = "ekf_offset_free+adaptive margins";
    for observer in ["open_loop", "offset_free", "ekf", "ekf_offset_free", adaptive] {
        let text = if observer == adaptive {
            base.replacen("kind = \"offset_free\"", "kind = \"ekf_offset_free\"", 1).replacen(
                "ts_min_k = 0.0",
                "ts_min_k = 0.0\nadaptive = { level = 0.9, initial_k = 0.5 }",
                1,
            )
        } else {
            base.replacen("kind = \"offset_free\"", &format!("kind = \"{observer}\""), 1)
        };
        let sc = Scenario::from_toml_str(&text).expect("scenario");
        let whole =
            run_day(&net, &sc, &profile, Policy::Nmpc(&model), &mut |_, _| {}).expect("day");
        let mut policy = Restarting {
            inner: NmpcController::new(&model, &sc, &[1, 2]).expect("controller"),
            model: &model,
            sc: &sc,
            restart_after: vec![0, 3, 4, 8],
            restarts: 0,
        };
        let parts = run_day_with(&net, &sc, &profile, &mut policy, &mut |_, _| {}).expect("day");
        assert_eq!(policy.restarts, 4, "{observer}");
        if observer == adaptive {
            let m = policy.inner.margins().state().adaptive.as_ref().expect("adaptive");
            assert!(!m.branches.is_empty(), "the margins' branches were restored");
        }
        let mut worst = 0.0f64;
        for (k, (a, b)) in whole.records.iter().zip(&parts.records).enumerate() {
            let d = (a.t0s_c - b.t0s_c).abs();
            worst = worst.max(d);
            assert!(
                d <= RESTART_TOL_K,
                "{observer}: T0s of sample {k}: {} vs {}",
                a.t0s_c,
                b.t0s_c
            );
            for (x, y) in a.out.ts_c.iter().zip(&b.out.ts_c) {
                assert!((x - y).abs() <= RESTART_TOL_K, "{observer}: Ts of sample {k}");
            }
            assert_eq!(a.status, b.status, "{observer}: status {k}");
        }
        // The same state restored twice gives the same day to the bit: the restart is
        // deterministic, and its only difference is the rebuilt QP solver's scaling.
        let mut again = Restarting {
            inner: NmpcController::new(&model, &sc, &[1, 2]).expect("controller"),
            model: &model,
            sc: &sc,
            restart_after: vec![0, 3, 4, 8],
            restarts: 0,
        };
        let twice = run_day_with(&net, &sc, &profile, &mut again, &mut |_, _| {}).expect("day");
        for (a, b) in parts.records.iter().zip(&twice.records) {
            assert_eq!(a.t0s_c.to_bits(), b.t0s_c.to_bits(), "{observer}");
        }
        eprintln!("{observer}: largest T0s difference after restarts {worst:e} K");
    }
}

#[test]
fn a_state_of_another_model_or_a_damaged_one_is_refused() {
    let model = tiny_model();
    let sc = Scenario::from_toml_str(&short_day(4, 2)).expect("scenario");
    let ctl = NmpcController::new(&model, &sc, &[1, 2]).expect("controller");
    let good = ctl.save_state();
    let refused = |edit: &dyn Fn(&mut ControllerState), needle: &str| {
        let mut s = good.clone();
        edit(&mut s);
        let mut c = NmpcController::new(&model, &sc, &[1, 2]).expect("controller");
        let e = c.restore_state(&s).expect_err(needle).to_string();
        assert!(e.contains(needle), "{needle}: {e}");
        // Nothing changed: the controller still saves the state it was built with.
        assert_eq!(c.save_state(), good, "{needle}");
    };
    refused(&|s| s.model = "gru (9 states)".into(), "saved for the model");
    refused(&|s| s.outputs.pop().map(|_| ()).unwrap_or(()), "saved for the model");
    refused(&|s| s.format = 2, "format 2");
    refused(&|s| s.last_t0s_c = f64::NAN, "last_t0s_c");
    refused(&|s| s.margins.fixed_k.push(1.0), "margins");
    refused(&|s| s.observer.kind = "ekf".into(), "observer");
    refused(&|s| s.observer.estimate.push(0.0), "observer");
    refused(&|s| s.noise_words = Some("12".into()), "measurement noise");
    // A damaged solver part is refused after the observer was checked, with nothing applied.
    let mut text = serde_json::to_value(&good).expect("json");
    text["warm_start"]["plan"] = serde_json::json!([1.0]);
    let s: ControllerState = serde_json::from_value(text).expect("reads");
    let mut c = NmpcController::new(&model, &sc, &[1, 2]).expect("controller");
    let e = c.restore_state(&s).expect_err("short plan").to_string();
    assert!(e.contains("warm start plan"), "{e}");
    assert_eq!(c.save_state(), good);
    let unknown = serde_json::to_string(&good).expect("json").replacen('{', "{\"bogus\":1,", 1);
    assert!(serde_json::from_str::<ControllerState>(&unknown).is_err());
}

/// A user's policy through `run_day_with`: a set-point that follows the price (high price,
/// low temperature) gets the horizon it asks for, and its choices reach the plant.
#[test]
fn a_user_policy_runs_the_day() {
    struct PriceFollower {
        seen: Vec<usize>,
    }
    impl StepPolicy for PriceFollower {
        fn name(&self) -> &str {
            "price_follower"
        }
        fn horizon_steps(&self) -> usize {
            3
        }
        fn decide(&mut self, input: &StepInput<'_>) -> Result<Decision, ControlError> {
            self.seen.push(input.price_eur_mwh.len() + input.ts_min_c.len());
            let t = if input.price_eur_mwh[0] > 100.0 { 70.0 } else { 80.0 };
            Ok(Decision::direct(t, StepStatus::Rule))
        }
    }
    let net = Network::from_toml_str(TINY).expect("tiny network");
    let profile = tiny_day(|h| if h < 1 { 40.0 } else { 200.0 }, 0.7, 0.8);
    let sc = Scenario::from_toml_str(&short_day(24, 0)).expect("scenario");
    let mut p = PriceFollower { seen: Vec::new() };
    let run = run_day_with(&net, &sc, &profile, &mut p, &mut |_, _| {}).expect("day");
    assert_eq!(p.seen, vec![6; 24]);
    let t0s: Vec<f64> = run.records.iter().map(|r| r.t0s_c).collect();
    assert_eq!(&t0s[..12], &[80.0; 12]);
    assert_eq!(&t0s[12..], &[70.0; 12]);
    assert!(run.metrics.energy_residual_mwh.abs() <= 1e-9 * run.metrics.heat_mwh);
    struct Broken;
    impl StepPolicy for Broken {
        fn name(&self) -> &str {
            "broken"
        }
        fn decide(&mut self, _: &StepInput<'_>) -> Result<Decision, ControlError> {
            Ok(Decision::direct(f64::NAN, StepStatus::Rule))
        }
    }
    let e = run_day_with(&net, &sc, &profile, &mut Broken, &mut |_, _| {}).expect_err("NaN");
    assert!(e.to_string().contains("policy at sample 0"), "{e}");
}
