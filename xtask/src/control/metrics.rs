//! The closed-loop day's performance indexes, computed on the plant's samples (never on the
//! model): the production cost `C_p`, the paper's loss `P_loss`, ground losses, heat produced,
//! delivered and unmet, the change of heat stored in the water, the cost corrected for it, and
//! the plant constraint violation in K·h.
//!
//! Per sample k of length τs (s), with the plant's sample means (kW) and end-of-sample
//! temperatures (°C):
//!
//! ```text
//! C_p        = Σ_k c_el(k) [€/MWh] · P0*(k) [MW] · τs/3600 [h] / η          (€)
//! P_loss     = (1/T) Σ_k (P0*(k) − Σ_i P_i(k))                                (kW, paper)
//! heat       = Σ_k P0*(k) τs,  delivered = Σ_k Σ_i P_del,i(k) τs,  ground = Σ_k P_g(k) τs
//! ΔE         = E_stored(end) − E_stored(start)
//! residual   = heat − delivered − ground − ΔE        (0 up to round-off: the plant conserves energy)
//! C_corr     = C_p − ΔE [MWh] · mean(c_el) / η      (heat drawn from storage bought back)
//! violation  = Σ_k τs/3600 · [ Σ_i (max(0, Ts_min(k) − Ts_i) + max(0, Ts_i − Ts_max))
//!                               + max(0, T0r_min − T0r) + max(0, T0r − T0r_max) ]   (K·h)
//! ```
//!
//! Where the cost goes: by the plant's energy balance P0* = P_del + P_g + Ṡ (Ṡ the rate of
//! change of the heat stored in the water), C_p splits into
//!
//! ```text
//! C_del      = Σ_k c_el P_del τs / η          heat delivered to the loads
//! C_ground   = Σ_k c_el P_g τs / η            ground losses
//! C_net      = ΔE · mean(c_el) / η            the day's net change of stored heat (= C_p − C_corr)
//! C_timing   = Σ_k c_el Ṡ τs / η − C_net      when heat was stored and drawn: Σ (c_el − mean) Ṡ τs / η
//! ```
//!
//! with Ṡ = P0* − P_del − P_g, so the four parts add up to C_p (C_timing up to the energy
//! residual times the mean price). Between two controllers that deliver the same heat, the
//! difference of cost is the difference of ground losses, of timing and of net storage.
//!
//! `P0*` is the station power averaged over the sample (the effective power the heat pump
//! produced), not the end-of-sample value of the CSV's `P0` column.

use serde::Serialize;

/// What the metrics need of one plant sample.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct StepSample {
    /// Electricity price of the sample, €/MWh.
    pub(crate) price_eur_mwh: f64,
    /// Station heat power averaged over the sample, kW.
    pub(crate) p0_kw: f64,
    /// Sum of the load demands, kW.
    pub(crate) demand_kw: f64,
    /// Heat delivered to the loads, sample mean, kW.
    pub(crate) delivered_kw: f64,
    /// Ground loss, sample mean, kW.
    pub(crate) ground_loss_kw: f64,
    /// Unmet demand, sample mean, kW.
    pub(crate) unmet_kw: f64,
    /// Return temperature at the station at the end of the sample, °C.
    pub(crate) t0r_c: f64,
    /// Supply temperature of every load at the end of the sample, °C.
    pub(crate) ts_c: Vec<f64>,
    /// Lower bound of the load supply temperatures at this sample, °C.
    pub(crate) ts_min_c: f64,
}

/// Constants of the indexes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct MetricParams {
    /// Sample time, s.
    pub(crate) tau_s: f64,
    /// Heat-pump COP.
    pub(crate) eta: f64,
    /// Upper bound of the load supply temperatures, °C.
    pub(crate) ts_max_c: f64,
    /// Lower bound of the return temperature, °C.
    pub(crate) t0r_min_c: f64,
    /// Upper bound of the return temperature, °C.
    pub(crate) t0r_max_c: f64,
    /// Mean price of the day, €/MWh (for the storage correction).
    pub(crate) mean_price_eur_mwh: f64,
}

/// The indexes of one closed-loop day.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub(crate) struct DayMetrics {
    /// C_p, €.
    pub(crate) cost_eur: f64,
    /// The paper's P_loss: mean of P0* − Σ P_i, kW.
    pub(crate) mean_loss_kw: f64,
    /// Mean ground loss, kW.
    pub(crate) mean_ground_loss_kw: f64,
    /// Heat produced at the station, MWh.
    pub(crate) heat_mwh: f64,
    /// Heat delivered to the loads, MWh.
    pub(crate) delivered_mwh: f64,
    /// Heat demanded by the loads, MWh.
    pub(crate) demand_mwh: f64,
    /// Demand not delivered, MWh.
    pub(crate) unmet_mwh: f64,
    /// Ground loss, MWh.
    pub(crate) ground_loss_mwh: f64,
    /// Heat stored in the water at the end minus at the start of the day, MWh.
    pub(crate) stored_heat_change_mwh: f64,
    /// heat − delivered − ground loss − stored change, MWh (energy bookkeeping; ≈ 0).
    pub(crate) energy_residual_mwh: f64,
    /// C_p corrected for the stored-heat change at the day's mean price / η, €.
    pub(crate) cost_corrected_eur: f64,
    /// Total plant constraint violation, K·h.
    pub(crate) violation_kh: f64,
    /// Of which load supply temperatures below their lower bound, K·h.
    pub(crate) violation_ts_low_kh: f64,
    /// Of which load supply temperatures above their upper bound, K·h.
    pub(crate) violation_ts_high_kh: f64,
    /// Of which the return temperature outside its bounds, K·h.
    pub(crate) violation_t0r_kh: f64,
    /// Largest shortfall of any load supply temperature below its lower bound, K.
    pub(crate) max_ts_shortfall_k: f64,
    /// C_p split by where the heat went (module doc): delivered, ground losses, timing of the
    /// stored heat, net stored-heat change; €.
    pub(crate) cost_delivered_eur: f64,
    pub(crate) cost_ground_loss_eur: f64,
    pub(crate) cost_storage_timing_eur: f64,
    pub(crate) cost_storage_net_eur: f64,
}

/// Computes the indexes of `samples`; `stored_start_kj` and `stored_end_kj` are the plant's
/// stored heat before the first and after the last sample.
pub(crate) fn day_metrics(
    samples: &[StepSample],
    p: &MetricParams,
    stored_start_kj: f64,
    stored_end_kj: f64,
) -> DayMetrics {
    const KWS_PER_MWH: f64 = 3.6e6;
    let h = p.tau_s / 3600.0;
    let mut m = DayMetrics {
        cost_eur: 0.0,
        mean_loss_kw: 0.0,
        mean_ground_loss_kw: 0.0,
        heat_mwh: 0.0,
        delivered_mwh: 0.0,
        demand_mwh: 0.0,
        unmet_mwh: 0.0,
        ground_loss_mwh: 0.0,
        stored_heat_change_mwh: (stored_end_kj - stored_start_kj) / KWS_PER_MWH,
        energy_residual_mwh: 0.0,
        cost_corrected_eur: 0.0,
        violation_kh: 0.0,
        violation_ts_low_kh: 0.0,
        violation_ts_high_kh: 0.0,
        violation_t0r_kh: 0.0,
        max_ts_shortfall_k: 0.0,
        cost_delivered_eur: 0.0,
        cost_ground_loss_eur: 0.0,
        cost_storage_timing_eur: 0.0,
        cost_storage_net_eur: 0.0,
    };
    let mut cost_storage = 0.0;
    for s in samples {
        let eur_per_kw = s.price_eur_mwh / 1000.0 * h / p.eta;
        m.cost_eur += eur_per_kw * s.p0_kw;
        m.cost_delivered_eur += eur_per_kw * s.delivered_kw;
        m.cost_ground_loss_eur += eur_per_kw * s.ground_loss_kw;
        cost_storage += eur_per_kw * (s.p0_kw - s.delivered_kw - s.ground_loss_kw);
        m.mean_loss_kw += s.p0_kw - s.demand_kw;
        m.mean_ground_loss_kw += s.ground_loss_kw;
        m.heat_mwh += s.p0_kw * p.tau_s / KWS_PER_MWH;
        m.delivered_mwh += s.delivered_kw * p.tau_s / KWS_PER_MWH;
        m.demand_mwh += s.demand_kw * p.tau_s / KWS_PER_MWH;
        m.unmet_mwh += s.unmet_kw * p.tau_s / KWS_PER_MWH;
        m.ground_loss_mwh += s.ground_loss_kw * p.tau_s / KWS_PER_MWH;
        for &ts in &s.ts_c {
            let low = (s.ts_min_c - ts).max(0.0);
            m.max_ts_shortfall_k = m.max_ts_shortfall_k.max(low);
            m.violation_ts_low_kh += low * h;
            m.violation_ts_high_kh += (ts - p.ts_max_c).max(0.0) * h;
        }
        m.violation_t0r_kh +=
            ((p.t0r_min_c - s.t0r_c).max(0.0) + (s.t0r_c - p.t0r_max_c).max(0.0)) * h;
    }
    let n = samples.len().max(1) as f64;
    m.mean_loss_kw /= n;
    m.mean_ground_loss_kw /= n;
    m.violation_kh = m.violation_ts_low_kh + m.violation_ts_high_kh + m.violation_t0r_kh;
    m.energy_residual_mwh =
        m.heat_mwh - m.delivered_mwh - m.ground_loss_mwh - m.stored_heat_change_mwh;
    m.cost_storage_net_eur = m.stored_heat_change_mwh * p.mean_price_eur_mwh / p.eta;
    m.cost_corrected_eur = m.cost_eur - m.cost_storage_net_eur;
    m.cost_storage_timing_eur = cost_storage - m.cost_storage_net_eur;
    m
}
