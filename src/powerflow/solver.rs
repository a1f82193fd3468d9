//! Newton-Raphson power flow on nodal current equations (domain.md sections 3, 3b).
//!
//! Unknowns: the voltages of all nodes except the reference. Residual: at every node
//! the sum of currents leaving it into branches, leakage and devices (KCL). Each device
//! is continuous and piecewise smooth; the Jacobian uses the derivative of the piece
//! active at the current iterate (a semismooth Newton / active-set method).
//! A DC/DC converter is a two-port: its output side is a device like the others; its
//! input (MVDC) side draws `P_in(u_out) / u_in`, stamped with the coupling
//! `d i_in / d u_out` too (an unsymmetric Jacobian; both LU paths take it).
//!
//! Safeguards (domain.md section 3b, plus what the property tests found):
//! - backtracking (Armijo) line search on the squared current residual, used from the
//!   `line_search_from_iteration`-th iteration on, for large steps, and whenever the
//!   full step leaves the domain of a constant-power train (u <= `min_train_voltage_v`)
//!   or the physical voltage box (`voltage_box_factor`);
//! - kink stepping: a step that would carry a device into a piece where Newton goes
//!   blind or astray (regeneration fully curtailed, traction cut off, inverter at its
//!   power limit) stops just short of the kink first;
//! - anti-chatter: a device whose piece switched more than `max_switches_before_relax`
//!   times in one solve gets, in the Jacobian only, the mean of the slopes of the two
//!   pieces it toggles between (an element of the generalised Jacobian). That ends the
//!   discrete cycle; the residual always uses the exact characteristic, so an accepted
//!   solution satisfies the exact model;
//! - fallbacks: warm start, then flat start, then a secant variant (constant-power
//!   sinks linearised by their secant conductance i/u >= 0 instead of the negative
//!   tangent, acceptance by validity only: a current-injection-like iteration that
//!   can cross the residual hills the descent test refuses), then, without motoring
//!   demand, both from raised starts (trains at the middle of their regeneration
//!   curtailment band, then just above the highest inversion threshold; traction
//!   substations open): regeneration beyond what an inverter may return is solved from
//!   above, where no local minimum of the residual norm lies between the start and the
//!   solution;
//! - convergence needs the raw (unclamped, not line-searched) Newton update below
//!   `voltage_tolerance_rel` times the voltage scale, or its a-posteriori error bound
//!   `q / (1 - q) |dV|` after two full steps contracting by `q` with no device changing
//!   piece (`contraction_estimate`), and every node's KCL residual below
//!   `kcl_tolerance_a`;
//! - a leakage conductance from every node to the reference keeps the network regular
//!   when it floats (every substation blocked).
//!
//! Cost: near the solution, once the update is small and no device changes piece, a
//! step reuses the factors of the last Jacobian (a chord step, `chord_steps`): it costs
//! a forward and backward substitution instead of a factorisation, and on the warm-
//! started steps of a simulation it replaces the confirming Newton step that the KCL
//! test would otherwise need. A warm-started solve begins with a chord step on the
//! factors of the previous solve when the element pattern is unchanged
//! (`chord_from_previous_solve`): between two timesteps the Jacobian barely moves.
//!
//! Voltage collapse (domain.md section 3: scale the demands until a solution exists):
//! if every direct attempt fails, all motoring demands get a common scale factor,
//! raised from 0 by continuation, each step warm-started from the last feasible scale
//! (step doubled after a success, halved after a failure; a bisection that always
//! starts from the nearest feasible point, so it follows the physical branch). Reaching
//! 1 gives a normal solution; otherwise the last feasible scale, found to
//! `collapse_fraction_tolerance`, is reported as `served_fraction` with
//! `voltage_collapse` set and the unserved power per train.

use super::PowerFlowError;
use super::device::{ConvModel, Piece, Point, SubModel, TrainModel};
use super::linear::{DenseLu, LinearSolverKind, NO_SLOT, Singular, SparseLu};
use super::network::{Branch, Network, SubstationKind, TrainInjection};
use super::solution::{
    ConverterResult, ConverterState, PowerBalance, PowerFlowSolution, SubstationResult,
    SubstationState, TrainResult, TrainState,
};
use super::structured::{StructuredLu, Topology};

/// Numerical settings of the power-flow solver.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SolverParameters {
    pub linear_solver: LinearSolverKind,
    /// `Auto` uses the dense LU up to this many unknowns (domain.md 3b: dense LU is only
    /// reasonable up to about 50 nodes).
    pub dense_max_unknowns: usize,
    pub max_iterations: usize,
    /// Convergence: raw Newton update `max |dV|` below this times `max(1 V, max |V|)`.
    pub voltage_tolerance_rel: f64,
    /// Convergence: KCL residual below this at every node. Default 1e-6 A: the bound
    /// every accepted solution is checked against (see `build_into`), and a twentieth
    /// of the current the leakage conductance itself draws at each node
    /// (`leakage_conductance_s` at 2 kV: 20 uA). With 1e-7 A the power flow of the
    /// reference study's peak hours takes 5.5 % more instructions, the 40-train bench
    /// step 4.4 % more (`results/bench/2026-12-14-perf8.md`), for voltages that agree
    /// to 1e-10 relative.
    pub kcl_tolerance_a: f64,
    /// Also accept an iterate whose estimated remaining error is below the voltage
    /// tolerance: after two consecutive full, raw Newton steps with no device changing
    /// piece, contracting by `q = |dV_k| / |dV_{k-1}|` at most
    /// `contraction_estimate_max_q`, the error of the new iterate is bounded by
    /// `q / (1 - q) |dV_k|` (the a-posteriori bound of a contraction). The KCL test
    /// still applies. Saves the confirming iteration whose update is only that error.
    pub contraction_estimate: bool,
    /// Largest contraction ratio for which the estimate is used.
    pub contraction_estimate_max_q: f64,
    /// Chord steps: near the solution, solve with the factors of the last Jacobian
    /// instead of factoring a new one (simplified Newton; Kelley, *Iterative Methods
    /// for Linear and Nonlinear Equations*, 1995, section 5.4). Allowed while every step
    /// since that factorisation was full with no device changing piece, their sum of
    /// `max |dV|` stays below `chord_max_drift_rel` times the reference voltage, and
    /// each chord step contracts by at most `contraction_estimate_max_q`. The
    /// convergence tests are the same as for Newton steps.
    pub chord_steps: bool,
    /// Largest summed update since the last factorisation for a chord step (relative
    /// to the reference voltage). Default 3e-3 (5 V at 1650 V): on the reference
    /// study's peak hours 1e-3, 3e-3 and 1e-2 cost the same within 0.3 % of the
    /// instructions (fewer factorisations against more chord steps).
    pub chord_max_drift_rel: f64,
    /// Warm-started solves begin with a chord step on the factors left by the previous
    /// solve, when they belong to the same element pattern (the usual case between two
    /// timesteps: the trains moved a few metres and their demands changed a little).
    /// Only factors computed during the previous solve are used, and the next step
    /// factors (stale factors contract too slowly for the KCL test); the step is checked
    /// like any other. Only the structured LU keeps its factors between solves. On the
    /// reference study's peak hours: 4.148 G -> 4.010 G instructions.
    pub chord_from_previous_solve: bool,
    /// After a step solved with factors computed in the same solve, evaluate the
    /// residual from the step instead of from the branches (`Problem::evaluate_after_step`:
    /// the branch currents' change is `G d = -f - D d`, known from the solve), which
    /// leaves the device evaluations and O(nodes) vector work. The result differs from
    /// a direct evaluation by the solve's rounding: on the reference study's peak hours,
    /// at every accepted iterate, by at most 2.3e-8 A (median 1e-8 A), against a
    /// `kcl_tolerance_a` of 1e-6 A (`results/bench/2026-12-15-perf10.md`). Steps on the
    /// previous solve's factors, whose branch part is the previous network's, are
    /// evaluated directly.
    pub implicit_residual: bool,
    /// Line search always on from this (1-based) iteration.
    pub line_search_from_iteration: usize,
    /// Line search also on when `max |dV|` exceeds this times the reference voltage.
    pub line_search_large_step_rel: f64,
    /// Armijo sufficient-decrease constant.
    pub line_search_armijo: f64,
    /// Step shrink factor per backtrack.
    pub line_search_shrink: f64,
    /// Smallest step fraction tried.
    pub line_search_min_step: f64,
    /// The step is scaled (as a whole) so that `max |dV|` is at most this times the
    /// reference voltage.
    pub max_step_rel: f64,
    /// Dead-zone step limiter: a train closer than this fraction of its derating or
    /// curtailment band to the dead-zone kink may step across it.
    pub kink_tolerance_rel: f64,
    /// Every device voltage of a solution is bounded by the largest source voltage
    /// (no-load, inversion threshold, regen curtailment end). Trial points beyond this
    /// factor times that bound are rejected by the line search.
    pub voltage_box_factor: f64,
    /// Fail an attempt after this many consecutive full steps out of the box.
    pub box_exit_limit: usize,
    /// Continuation after a failed direct solve: first increment of the demand scale.
    pub continuation_initial_step: f64,
    /// Piece switches of one device before its Jacobian slope is relaxed.
    pub max_switches_before_relax: u32,
    /// Give up after this many consecutive iterations without residual decrease.
    pub stall_limit: usize,
    /// Conductance from every non-reference node to the reference (S).
    pub leakage_conductance_s: f64,
    /// Constant-power pieces are undefined at or below this train voltage.
    pub min_train_voltage_v: f64,
    /// Collapse continuation stops when its demand-scale step falls below this.
    pub collapse_fraction_tolerance: f64,
    /// Limit on continuation steps after a failed direct solve.
    pub max_continuation_steps: usize,
    /// Flat start: each train is a weak source of the reference voltage behind this
    /// resistance, so that islands without a substation start near line voltage.
    pub flat_start_train_resistance_ohm: f64,
    /// Accepted solutions must close the power balance to this relative error.
    pub balance_tolerance_rel: f64,
}

impl Default for SolverParameters {
    fn default() -> Self {
        Self {
            linear_solver: LinearSolverKind::Structured,
            dense_max_unknowns: 40,
            max_iterations: 60,
            voltage_tolerance_rel: 1e-6,
            kcl_tolerance_a: 1e-6,
            contraction_estimate: true,
            contraction_estimate_max_q: 0.1,
            chord_steps: true,
            chord_max_drift_rel: 3e-3,
            chord_from_previous_solve: true,
            implicit_residual: true,
            line_search_from_iteration: 4,
            line_search_large_step_rel: 0.1,
            line_search_armijo: 1e-4,
            line_search_shrink: 0.5,
            line_search_min_step: 1.0 / 1024.0,
            max_step_rel: 0.5,
            kink_tolerance_rel: 1e-3,
            voltage_box_factor: 1.25,
            box_exit_limit: 3,
            continuation_initial_step: 0.25,
            max_switches_before_relax: 6,
            stall_limit: 10,
            // 1e-8 S at 2 kV leaks 20 uA per node: negligible against train currents,
            // large enough to keep a floating network's Jacobian well defined.
            leakage_conductance_s: 1e-8,
            min_train_voltage_v: 1.0,
            collapse_fraction_tolerance: 1e-4,
            max_continuation_steps: 100,
            flat_start_train_resistance_ohm: 1e4,
            balance_tolerance_rel: 1e-6,
        }
    }
}

/// Matrix slots of a two-terminal element: (a,a), (b,b), (a,b), (b,a).
#[derive(Debug, Clone, Copy)]
struct Stamp {
    slots: [usize; 4],
}

impl Stamp {
    #[inline]
    fn add(&self, values: &mut [f64], g: f64) {
        let [aa, bb, ab, ba] = self.slots;
        if aa != NO_SLOT {
            values[aa] += g;
        }
        if bb != NO_SLOT {
            values[bb] += g;
        }
        if ab != NO_SLOT {
            values[ab] -= g;
        }
        if ba != NO_SLOT {
            values[ba] -= g;
        }
    }
}

/// The partially pivoted LU paths (dense, faer sparse): matrix layout and workspaces.
/// Used when requested, and as the fallback of the structured solver.
#[derive(Debug, Default)]
struct Pivoted {
    use_dense: bool,
    dense: DenseLu,
    sparse: SparseLu,
    values: Vec<f64>,
    /// node -> unknown index (NO_SLOT for the reference).
    unk: Vec<usize>,
    /// unknown index -> node.
    node_of: Vec<usize>,
    diag: Vec<usize>,
    /// One stamp per two-terminal element, in the order of `Topology::two`.
    two_st: Vec<Stamp>,
    /// Converter coupling terms: rows input (pos, neg) x columns output (pos, neg):
    /// (ip,op), (ip,on), (in,op), (in,on).
    conv_x_st: Vec<[usize; 4]>,
    /// Right-hand side in unknown order.
    rhs: Vec<f64>,
}

impl Pivoted {
    fn build(&mut self, topo: &Topology, use_dense: bool) {
        let n = topo.node_count;
        self.unk.clear();
        self.node_of.clear();
        for node in 0..n {
            if node == topo.reference {
                self.unk.push(NO_SLOT);
            } else {
                self.unk.push(self.node_of.len());
                self.node_of.push(node);
            }
        }
        let m = self.node_of.len();
        self.use_dense = use_dense;
        let pairs = topo
            .two
            .iter()
            .map(|&[a, b]| (a as usize, b as usize))
            .chain(topo.coupling.iter().flat_map(|&[ip, ineg, op, on]| {
                let (ip, ineg, op, on) = (ip as usize, ineg as usize, op as usize, on as usize);
                [(ip, op), (ip, on), (ineg, op), (ineg, on)]
            }));
        if self.use_dense {
            self.dense.set_size(m);
        } else {
            self.sparse.begin(m);
            for (a, b) in pairs {
                let (ua, ub) = (self.unk[a], self.unk[b]);
                if ua != NO_SLOT && ub != NO_SLOT {
                    self.sparse.add_entry(ua, ub);
                    self.sparse.add_entry(ub, ua);
                }
            }
            self.sparse.finish();
        }
        let slot = |this: &Self, r: usize, c: usize| -> usize {
            if r == NO_SLOT || c == NO_SLOT {
                NO_SLOT
            } else if this.use_dense {
                this.dense.slot(r, c)
            } else {
                this.sparse.slot(r, c)
            }
        };
        let stamp = |this: &Self, a: usize, b: usize| -> Stamp {
            let (ua, ub) = (this.unk[a], this.unk[b]);
            Stamp {
                slots: [
                    slot(this, ua, ua),
                    slot(this, ub, ub),
                    slot(this, ua, ub),
                    slot(this, ub, ua),
                ],
            }
        };
        let mut diag = std::mem::take(&mut self.diag);
        diag.clear();
        diag.extend((0..m).map(|k| slot(self, k, k)));
        self.diag = diag;
        let mut st = std::mem::take(&mut self.two_st);
        st.clear();
        st.extend(
            topo.two
                .iter()
                .map(|&[a, b]| stamp(self, a as usize, b as usize)),
        );
        self.two_st = st;
        let mut xst = std::mem::take(&mut self.conv_x_st);
        xst.clear();
        xst.extend(topo.coupling.iter().map(|&[ip, ineg, op, on]| {
            let (ip, ineg) = (self.unk[ip as usize], self.unk[ineg as usize]);
            let (op, on) = (self.unk[op as usize], self.unk[on as usize]);
            [
                slot(self, ip, op),
                slot(self, ip, on),
                slot(self, ineg, op),
                slot(self, ineg, on),
            ]
        }));
        self.conv_x_st = xst;
        let len = if self.use_dense {
            self.dense.value_len()
        } else {
            self.sparse.value_len()
        };
        self.values.clear();
        self.values.resize(len, 0.0);
    }

    /// Assembles the matrix from the element conductances `g` (see [`Topology`]) and
    /// solves in place (`b` indexed by node).
    fn solve(&mut self, g: &[f64], leak: f64, b: &mut [f64]) -> Result<(), Singular> {
        self.values.fill(0.0);
        for &d in &self.diag {
            self.values[d] += leak;
        }
        for (st, &gv) in self.two_st.iter().zip(g) {
            st.add(&mut self.values, gv);
        }
        let nt = self.two_st.len();
        for (x, &gx) in self.conv_x_st.iter().zip(&g[nt..]) {
            let [pp, pn, np, nn] = *x;
            for (slot, sign) in [(pp, 1.0), (pn, -1.0), (np, -1.0), (nn, 1.0)] {
                if slot != NO_SLOT {
                    self.values[slot] += sign * gx;
                }
            }
        }
        self.rhs.clear();
        self.rhs.extend(self.node_of.iter().map(|&i| b[i]));
        let r = if self.use_dense {
            self.dense.solve(&self.values, &mut self.rhs)
        } else {
            self.sparse.solve(&self.values, &mut self.rhs)
        };
        for (&i, &x) in self.node_of.iter().zip(&self.rhs) {
            b[i] = x;
        }
        r
    }
}

/// Linear-algebra backend of the Newton step: the element conductances of the current
/// Jacobian, the structured LU (default) and the pivoted LU (on request, or as the
/// fallback when the structured LU meets a small pivot or a too wide front).
///
/// Element order (the index into `g`, see [`Topology`]): branches, substations, trains,
/// converter outputs, converter inputs (two-terminal), then converter couplings.
#[derive(Debug, Default)]
struct Linear {
    kind: LinearSolverKind,
    dense_max_unknowns: usize,
    leak: f64,
    topo: Topology,
    g: Vec<f64>,
    /// Offsets into `g`: devices (substations, trains, converter outputs), converter
    /// inputs, couplings.
    dev0: usize,
    cin0: usize,
    cx0: usize,
    structured: StructuredLu,
    /// The structured analysis of the current topology succeeded.
    structured_ok: bool,
    pivoted: Pivoted,
    pivoted_ready: bool,
    /// Backend used by the last solve.
    last_used: LinearSolverKind,
    /// Copy of the right-hand side (restarted on the pivoted path after a failure).
    backup: Vec<f64>,
    /// Structured solves that fell back to the pivoted LU (statistics).
    fallbacks: usize,
}

/// Element terminals of a network with its trains, in the order of [`Linear`].
pub(super) fn fill_topology(t: &mut Topology, net: &Network, trains: &[TrainInjection]) {
    t.clear();
    t.node_count = net.node_count;
    t.reference = net.reference_node;
    let pair = |a: usize, b: usize| [a as u32, b as u32];
    t.two
        .extend(net.branches.iter().map(|b| pair(b.from, b.to)));
    t.branches = net.branches.len();
    t.two
        .extend(net.substations.iter().map(|s| pair(s.pos_node, s.neg_node)));
    let tr0 = t.two.len();
    t.two
        .extend(trains.iter().map(|tr| pair(tr.pos_node, tr.neg_node)));
    t.free = (tr0, t.two.len());
    t.two.extend(
        net.converters
            .iter()
            .map(|c| pair(c.output_pos_node, c.output_neg_node)),
    );
    t.two.extend(
        net.converters
            .iter()
            .map(|c| pair(c.input_pos_node, c.input_neg_node)),
    );
    t.coupling.extend(net.converters.iter().map(|c| {
        [
            c.input_pos_node as u32,
            c.input_neg_node as u32,
            c.output_pos_node as u32,
            c.output_neg_node as u32,
        ]
    }));
}

impl Linear {
    /// Sets up the element list of a network with its trains, the constant branch
    /// conductances and the analysis of the chosen backend.
    fn prepare(&mut self, net: &Network, trains: &[TrainInjection], params: &SolverParameters) {
        fill_topology(&mut self.topo, net, trains);
        let t = &self.topo;
        let nc = net.converters.len();
        self.dev0 = net.branches.len();
        self.cin0 = t.two.len() - nc;
        self.cx0 = t.two.len();
        self.g.clear();
        self.g
            .extend(net.branches.iter().map(|b| 1.0 / b.resistance_ohm));
        self.g.resize(t.two.len() + nc, 0.0);
        self.leak = params.leakage_conductance_s;
        self.kind = params.linear_solver;
        self.dense_max_unknowns = params.dense_max_unknowns;
        self.pivoted_ready = false;
        self.structured_ok = false;
        let unknowns = net.node_count - usize::from(net.reference_node < net.node_count);
        match self.kind {
            LinearSolverKind::Structured => {
                self.structured_ok = self.structured.analyse(&self.topo).is_ok();
            }
            LinearSolverKind::Dense => self.build_pivoted(true),
            LinearSolverKind::Sparse => self.build_pivoted(false),
            LinearSolverKind::Auto => self.build_pivoted(unknowns <= self.dense_max_unknowns),
        }
    }

    fn build_pivoted(&mut self, use_dense: bool) {
        self.pivoted.build(&self.topo, use_dense);
        self.pivoted_ready = true;
    }

    /// Branch conductances `1 / R`.
    fn branch_g(&self) -> &[f64] {
        &self.g[..self.dev0]
    }

    /// Slope of device `k` (substations, then trains, then converter outputs).
    #[inline]
    fn set_device(&mut self, k: usize, g: f64) {
        self.g[self.dev0 + k] = g;
    }

    /// Every slope after the branches (devices, converter inputs, couplings), as the last
    /// factorisation used them.
    fn device_g(&self) -> &[f64] {
        &self.g[self.dev0..]
    }

    /// Slopes of the first `n` devices, as written one by one by [`Linear::set_device`].
    #[inline]
    fn device_slopes_mut(&mut self, n: usize) -> &mut [f64] {
        &mut self.g[self.dev0..self.dev0 + n]
    }

    /// Slope of converter `c`'s input side.
    #[inline]
    fn set_conv_in(&mut self, c: usize, g: f64) {
        self.g[self.cin0 + c] = g;
    }

    /// Converter `c`'s coupling `g_x = d i_in / d u_out` (input current leaving the
    /// input positive node, output voltage `V_op - V_on`).
    #[inline]
    fn set_coupling(&mut self, c: usize, gx: f64) {
        self.g[self.cx0 + c] = gx;
    }

    /// Solves `J x = b` in place; `b` is indexed by node, its reference entry must be 0
    /// and stays 0.
    fn solve(&mut self, b: &mut [f64]) -> Result<(), Singular> {
        if self.kind == LinearSolverKind::Structured && self.structured_ok {
            self.backup.clear();
            self.backup.extend_from_slice(b);
            match self.structured.factor_solve(&self.g, self.leak, b) {
                Ok(()) => {
                    self.last_used = LinearSolverKind::Structured;
                    return if b.iter().all(|x| x.is_finite()) {
                        Ok(())
                    } else {
                        Err(Singular)
                    };
                }
                Err(_) => {
                    self.fallbacks += 1;
                    b.copy_from_slice(&self.backup);
                }
            }
        }
        if self.kind == LinearSolverKind::Structured && !self.structured_ok {
            // Front too wide for the structured LU.
            self.fallbacks += 1;
        }
        if !self.pivoted_ready {
            let unknowns = self.pivoted_unknowns();
            self.build_pivoted(unknowns <= self.dense_max_unknowns);
        }
        self.last_used = if self.pivoted.use_dense {
            LinearSolverKind::Dense
        } else {
            LinearSolverKind::Sparse
        };
        self.pivoted.solve(&self.g, self.leak, b)?;
        if b.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(Singular)
        }
    }

    /// Solves `J x = b` in place with the factors of the last solve (a chord step);
    /// fails when there are none to reuse (then `b` is unspecified). Only the
    /// structured LU keeps its factors.
    fn solve_factored(&mut self, b: &mut [f64]) -> Result<(), Singular> {
        if self.last_used != LinearSolverKind::Structured {
            return Err(Singular);
        }
        self.structured.solve_factored(b).map_err(|_| Singular)?;
        if b.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(Singular)
        }
    }

    fn pivoted_unknowns(&self) -> usize {
        let t = &self.topo;
        t.node_count - usize::from(t.reference < t.node_count)
    }
}

/// Residual evaluation at one voltage vector.
#[derive(Debug, Clone, Default)]
struct Eval {
    v: Vec<f64>,
    f: Vec<f64>,
    pts: Vec<Point>,
    /// Converter input sides.
    cin: Vec<ConvIn>,
    /// Sum of squared residuals over the unknown nodes.
    merit: f64,
    /// Largest |residual| over all nodes.
    max_f: f64,
    valid: bool,
    /// Some device voltage exceeds `Problem::u_cap`.
    out_of_box: bool,
}

/// Input side of a converter at one iterate: current leaving the input positive node,
/// its derivatives in the input and the output voltage.
#[derive(Debug, Clone, Copy, Default)]
struct ConvIn {
    i: f64,
    g_in: f64,
    g_x: f64,
}

/// Point of a device whose characteristic is undefined at the iterate (or not yet
/// evaluated).
const IDLE_POINT: Point = Point {
    i: 0.0,
    g: 0.0,
    piece: Piece::TrIdle,
};

/// Immutable description of one Newton problem (network, trains, scaled models).
struct Problem<'a> {
    net: &'a Network,
    subs: &'a [SubModel],
    tms: &'a [TrainModel],
    convs: &'a [ConvModel],
    params: &'a SolverParameters,
    /// Branch conductances `1 / R`.
    gb: &'a [f64],
    /// Element terminals in the order of [`Linear`] (`Topology::two`): branches,
    /// substations, trains, converter outputs, converter inputs.
    two: &'a [[u32; 2]],
    v_ref: f64,
    /// Bound on |device voltage| (see `voltage_cap`).
    u_cap: f64,
}

impl Problem<'_> {
    fn dev_nodes(&self, k: usize) -> (usize, usize) {
        let [a, b] = self.two[self.gb.len() + k];
        (a as usize, b as usize)
    }

    fn piece_slope(&self, k: usize, piece: Piece, u: f64) -> f64 {
        let (ns, nt) = (self.subs.len(), self.tms.len());
        if k < ns {
            self.subs[k].piece_eval(piece, u).1
        } else if k < ns + nt {
            self.tms[k - ns].piece_eval(piece, u).1
        } else {
            self.convs[k - ns - nt].piece_eval(piece, u).1
        }
    }

    /// Fills `e.f`, `e.pts`, `e.merit`, `e.max_f`, `e.valid` from `e.v`.
    fn evaluate(&self, e: &mut Eval) {
        let n = self.net.node_count;
        e.f.resize(n, 0.0);
        self.linear_currents(&e.v[..n], &mut e.f[..n]);
        let (valid, umax) = self.device_currents(e);
        self.finish(e, valid, umax);
    }

    /// [`Self::evaluate`] at `e.v = cur.v + alpha d`, where `d` solves `J d = -f(cur.v)`
    /// (reference row excluded) with a Jacobian `J` whose slopes after the branches are
    /// `g` (element order of [`Linear`]) and whose branch part is this problem's. The
    /// linear part of the residual then needs no branch loop: with `G` the branch and
    /// leakage matrix, `G d = -f(cur.v) - D d`, so
    /// `f(v) = (1 - alpha) f(cur.v) + f_dev(v) - f_dev(cur.v) - alpha D d` on every row
    /// but the reference's, which is minus the sum of the others (every element's
    /// current leaves one node and enters another). Exact up to the rounding of the
    /// solve (see `SolverParameters::implicit_residual`).
    fn evaluate_after_step(&self, cur: &Eval, alpha: f64, d: &[f64], g: &[f64], e: &mut Eval) {
        let n = self.net.node_count;
        e.f.resize(n, 0.0);
        let f = &mut e.f[..n];
        if alpha == 1.0 {
            f.fill(0.0);
        } else {
            for (t, &c) in f.iter_mut().zip(&cur.f[..n]) {
                *t = (1.0 - alpha) * c;
            }
        }
        // Minus the devices' currents at `cur.v` and their linearised change `alpha D d`:
        // two-terminal devices (substations, trains, converter outputs, converter inputs),
        // then the converters' couplings (input current against output voltage).
        let (ndev, nc) = (
            self.subs.len() + self.tms.len() + self.convs.len(),
            self.convs.len(),
        );
        let nb = self.gb.len();
        let d = &d[..n];
        let dev_nodes = &self.two[nb..nb + ndev + nc];
        let currents = cur.pts[..ndev]
            .iter()
            .map(|p| p.i)
            .chain(cur.cin[..nc].iter().map(|c| c.i));
        for ((&[a, b], &gj), i) in dev_nodes.iter().zip(g).zip(currents) {
            let (a, b) = (a as usize, b as usize);
            let c = i + alpha * gj * (d[a] - d[b]);
            f[a] -= c;
            f[b] += c;
        }
        for (cv, &gx) in self.net.converters.iter().zip(&g[ndev + nc..]) {
            let x = alpha * gx * (d[cv.output_pos_node] - d[cv.output_neg_node]);
            f[cv.input_pos_node] -= x;
            f[cv.input_neg_node] += x;
        }
        let (valid, umax) = self.device_currents(e);
        self.finish_after_step(e, valid, umax);
    }

    /// Leakage and branch currents leaving each node at `v` into `f`.
    fn linear_currents(&self, v: &[f64], f: &mut [f64]) {
        let r = self.net.reference_node;
        let leak = self.params.leakage_conductance_s;
        let nb = self.gb.len();
        // Element terminals: branches, substations, trains, converter outputs, converter
        // inputs (see `fill_topology`).
        let br_nodes = &self.two[..nb];
        // Leakage to the reference: every node but the reference, summed into the
        // reference row (the reference's own term is 0).
        for (fi, &vi) in f.iter_mut().zip(v) {
            *fi = leak * vi;
        }
        f[r] = 0.0;
        f[r] = 0.0 - sum(f);
        // Branches in order, two per loop step (measured 3 % cheaper than one).
        let mut branch = |&[a, b]: &[u32; 2], g: f64| {
            let (a, b) = (a as usize, b as usize);
            let c = (v[a] - v[b]) * g;
            f[a] += c;
            f[b] -= c;
        };
        for (ab2, g2) in br_nodes.chunks_exact(2).zip(self.gb.chunks_exact(2)) {
            branch(&ab2[0], g2[0]);
            branch(&ab2[1], g2[1]);
        }
        let odd = nb & !1;
        for (ab, &g) in br_nodes[odd..].iter().zip(&self.gb[odd..]) {
            branch(ab, g);
        }
    }

    /// Adds the device currents at `e.v` to `e.f` and fills `e.pts`, `e.cin`; returns
    /// whether every device is defined there and the largest |device voltage|.
    fn device_currents(&self, e: &mut Eval) -> (bool, f64) {
        let net = self.net;
        let n = net.node_count;
        let umin = self.params.min_train_voltage_v;
        let (ns, nt, nc) = (self.subs.len(), self.tms.len(), self.convs.len());
        let nb = self.gb.len();
        let ndev = ns + nt + nc;
        e.pts.resize(ndev, IDLE_POINT);
        e.cin.resize(nc, ConvIn::default());
        let v = &e.v[..n];
        let f = &mut e.f[..n];
        let mut valid = true;
        // Largest |device voltage| (NaN ignored): some device is out of the box iff it
        // exceeds `cap`.
        let mut umax = 0.0f64;
        let mut track = |u: f64| {
            let a = u.abs();
            umax = if a > umax { a } else { umax };
        };
        let sub_nodes = &self.two[nb..nb + ns];
        for ((&[a, b], m), pt) in sub_nodes.iter().zip(self.subs).zip(&mut e.pts[..ns]) {
            let (a, b) = (a as usize, b as usize);
            let u = v[a] - v[b];
            track(u);
            let p = m.eval(u);
            f[a] += p.i;
            f[b] -= p.i;
            *pt = p;
        }
        let tr_nodes = &self.two[nb + ns..nb + ns + nt];
        for ((&[a, b], m), pt) in tr_nodes.iter().zip(self.tms).zip(&mut e.pts[ns..ns + nt]) {
            let (a, b) = (a as usize, b as usize);
            let u = v[a] - v[b];
            track(u);
            match m.eval(u, umin) {
                Some(p) => {
                    f[a] += p.i;
                    f[b] -= p.i;
                    *pt = p;
                }
                None => {
                    valid = false;
                    *pt = IDLE_POINT;
                }
            }
        }
        let cvo_nodes = &self.two[nb + ns + nt..nb + ndev];
        let cvi_nodes = &self.two[nb + ndev..nb + ndev + nc];
        for ((((&[op, on], &[ip, ineg]), m), pt), cin) in cvo_nodes
            .iter()
            .zip(cvi_nodes)
            .zip(self.convs)
            .zip(&mut e.pts[ns + nt..])
            .zip(&mut e.cin)
        {
            let (op, on, ip, ineg) = (op as usize, on as usize, ip as usize, ineg as usize);
            let uo = v[op] - v[on];
            let ui = v[ip] - v[ineg];
            track(uo);
            track(ui);
            let Some(p) = m.eval(uo, umin) else {
                valid = false;
                *pt = Point {
                    i: 0.0,
                    g: 0.0,
                    piece: Piece::CvFeed,
                };
                *cin = ConvIn::default();
                continue;
            };
            f[op] += p.i;
            f[on] -= p.i;
            *pt = p;
            // Input side: constant power P_in(u_out), i_in = P_in / u_in.
            let (p_in, dp_in) = m.input_power(p.piece, uo);
            let ci = if ui > umin {
                ConvIn {
                    i: p_in / ui,
                    g_in: -p_in / (ui * ui),
                    g_x: dp_in / ui,
                }
            } else {
                valid &= p_in == 0.0;
                ConvIn::default()
            };
            f[ip] += ci.i;
            f[ineg] -= ci.i;
            *cin = ci;
        }
        (valid, umax)
    }

    /// [`Self::finish`] after [`Self::evaluate_after_step`], with the reference row set
    /// to minus the sum of the others.
    fn finish_after_step(&self, e: &mut Eval, valid: bool, umax: f64) {
        let r = self.net.reference_node;
        let f = &mut e.f[..self.net.node_count];
        f[r] = 0.0;
        f[r] = -sum(f);
        self.finish(e, valid, umax);
    }

    /// The norms of `e.f` and the validity flags of `e`.
    fn finish(&self, e: &mut Eval, mut valid: bool, umax: f64) {
        let r = self.net.reference_node;
        let f = &mut e.f[..self.net.node_count];
        // Squared residual over the unknowns (the reference row excluded), largest
        // residual over all nodes.
        let oob = umax > self.u_cap;
        let fr = std::mem::replace(&mut f[r], 0.0);
        let (mut merit, max_f) = sum_sq_and_max_abs(f);
        let max_f = max_f.max(fr.abs());
        f[r] = fr;
        if !(merit.is_finite() && valid && !oob) {
            valid = false;
            merit = f64::INFINITY;
        }
        e.valid = valid;
        e.out_of_box = oob;
        e.merit = merit;
        e.max_f = max_f;
    }
}

/// Largest of `init` and the `|x_i|` (NaN entries are ignored, as by `f64::max`), in
/// four independent lanes.
fn max_abs(x: &[f64], init: f64) -> f64 {
    let mut m = [init; 4];
    let chunks = x.chunks_exact(4);
    for &v in chunks.remainder() {
        let a = v.abs();
        m[0] = if a > m[0] { a } else { m[0] };
    }
    for c in chunks {
        for j in 0..4 {
            let a = c[j].abs();
            m[j] = if a > m[j] { a } else { m[j] };
        }
    }
    m[0].max(m[1]).max(m[2].max(m[3]))
}

/// [`sum_sq`] and [`max_abs`] (from 0) in one pass, each with its own lanes and order.
fn sum_sq_and_max_abs(x: &[f64]) -> (f64, f64) {
    let (mut s, mut m) = ([0.0f64; 4], [0.0f64; 4]);
    let chunks = x.chunks_exact(4);
    for &v in chunks.remainder() {
        s[0] += v * v;
        let a = v.abs();
        m[0] = if a > m[0] { a } else { m[0] };
    }
    for c in chunks {
        for j in 0..4 {
            s[j] += c[j] * c[j];
            let a = c[j].abs();
            m[j] = if a > m[j] { a } else { m[j] };
        }
    }
    (
        (s[0] + s[1]) + (s[2] + s[3]),
        m[0].max(m[1]).max(m[2].max(m[3])),
    )
}

/// Dot product, in four independent lanes.
fn dot(x: &[f64], y: &[f64]) -> f64 {
    // Entry `k` into lane `k mod 4`, in order; by chunks, so that the lanes stay in
    // registers (indexed by `k & 3` they went through the stack).
    let n = x.len().min(y.len());
    let (x, y) = (&x[..n], &y[..n]);
    let mut s = [0.0f64; 4];
    for (a, b) in x.chunks_exact(4).zip(y.chunks_exact(4)) {
        for j in 0..4 {
            s[j] += a[j] * b[j];
        }
    }
    let tail = n - n % 4;
    for (j, (a, b)) in x[tail..].iter().zip(&y[tail..]).enumerate() {
        s[j] += a * b;
    }
    (s[0] + s[1]) + (s[2] + s[3])
}

/// Sum of squares, in four independent lanes.
fn sum_sq(x: &[f64]) -> f64 {
    lane_sum(x, |v| v * v)
}

/// Sum, in four independent lanes (one chain of additions over every node would be
/// the longest serial chain of a residual evaluation: `results/bench/2026-12-15-perf11.md`).
fn sum(x: &[f64]) -> f64 {
    lane_sum(x, |v| v)
}

/// `sum term(x_i)` in four lanes (entry `i` into lane `i mod 4` of the full chunks of
/// four, the remainder into lane 0 first), added pairwise at the end.
#[inline(always)]
fn lane_sum(x: &[f64], term: impl Fn(f64) -> f64) -> f64 {
    let mut s = [0.0f64; 4];
    let chunks = x.chunks_exact(4);
    for &v in chunks.remainder() {
        s[0] += term(v);
    }
    for c in chunks {
        for j in 0..4 {
            s[j] += term(c[j]);
        }
    }
    (s[0] + s[1]) + (s[2] + s[3])
}

/// Why one Newton attempt failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Fail {
    Singular,
    InvalidStart,
    NoValidStep,
    Stalled,
    /// The Newton direction kept leaving the physical voltage box (a spurious root of
    /// constant-power devices at infinite voltage).
    Diverged,
    MaxIterations,
}

/// Mutable Newton state, kept between solves to avoid reallocations.
#[derive(Debug, Default)]
struct NewtonState {
    cur: Eval,
    trial: Eval,
    d: Vec<f64>,
    switches: Vec<u32>,
    other: Vec<Piece>,
    /// Iterations of the last attempt (successful or not).
    last_iterations: usize,
    /// Statistics: Newton steps with a new factorisation, chord steps.
    factored_steps: u64,
    chord_steps: u64,
    /// Statistics: runs in which a device changed piece after the first iteration (the
    /// next step, if one follows, is factored; on long lines most runs have one).
    late_switch_runs: u64,
    /// The last `run` factored a Jacobian (so the factors in `Linear` are at most one
    /// solve old).
    factored_last_run: bool,
}

impl NewtonState {
    /// Evaluates `cur.v + alpha d` into `trial` (`d` is 0 at the reference): from the
    /// step when `d` was solved with factors of this problem whose slopes after the
    /// branches are `step_g` ([`Problem::evaluate_after_step`]), else directly.
    fn trial_at(&mut self, prob: &Problem, alpha: f64, step_g: Option<&[f64]>) {
        let t = &mut self.trial;
        t.v.resize(self.cur.v.len(), 0.0);
        for ((tv, &v), &d) in t.v.iter_mut().zip(&self.cur.v).zip(&self.d) {
            *tv = v + alpha * d;
        }
        match step_g {
            Some(g) => prob.evaluate_after_step(&self.cur, alpha, &self.d, g, t),
            None => prob.evaluate(t),
        }
    }

    /// Applies the kink-stepping limiters of every device to the step `self.d`.
    fn dead_zone_cap(&self, prob: &Problem, mut alpha: f64) -> f64 {
        let tol = prob.params.kink_tolerance_rel;
        let n = self.cur.v.len();
        let (v, d) = (&self.cur.v[..n], &self.d[..n]);
        let (ns, nt) = (prob.subs.len(), prob.tms.len());
        let dev = &prob.two[prob.gb.len()..];
        let (sub_nodes, rest) = dev.split_at(ns);
        let (tr_nodes, cvo_nodes) = rest.split_at(nt);
        let ud = |[a, b]: [u32; 2]| {
            let (a, b) = (a as usize, b as usize);
            (v[a] - v[b], d[a] - d[b])
        };
        for (&ab, m) in tr_nodes.iter().zip(prob.tms) {
            let (u, du) = ud(ab);
            alpha = m.dead_zone_cap(u, du, alpha, tol);
        }
        for (&ab, m) in sub_nodes.iter().zip(prob.subs) {
            let (u, du) = ud(ab);
            alpha = m.limit_entry_cap(u, du, alpha, tol * (m.u_limit - m.uth).max(1.0));
        }
        for (&ab, m) in cvo_nodes.iter().zip(prob.convs) {
            let (u, du) = ud(ab);
            alpha = m.limit_entry_cap(u, du, alpha, tol);
        }
        alpha
    }

    /// `d = -f` (0 at the reference `r`): the right-hand side of the Newton system.
    fn newton_rhs(&mut self, r: usize) {
        self.d.resize(self.cur.f.len(), 0.0);
        for (d, &f) in self.d.iter_mut().zip(&self.cur.f) {
            *d = -f;
        }
        self.d[r] = 0.0;
    }

    /// Device slopes of the Jacobian at the current iterate (anti-chatter means and
    /// secant conductances applied) into `lin`.
    fn set_jacobian(&self, prob: &Problem, lin: &mut Linear, secant: bool) {
        let p = prob.params;
        let relax = p.max_switches_before_relax;
        let ndev = prob.subs.len() + prob.tms.len() + prob.convs.len();
        let nc0 = prob.subs.len() + prob.tms.len();
        let devs = self.cur.pts[..ndev]
            .iter()
            .zip(&self.switches[..ndev])
            .zip(&self.other[..ndev])
            .zip(lin.device_slopes_mut(ndev));
        for (k, (((pt, &sw), &other), gk)) in devs.enumerate() {
            let mut g = pt.g;
            if sw > relax && other != pt.piece {
                let (a, b) = prob.dev_nodes(k);
                let u = self.cur.v[a] - self.cur.v[b];
                let g2 = prob.piece_slope(k, other, u);
                if g2.is_finite() {
                    g = 0.5 * (g + g2);
                }
            }
            if secant && g < 0.0 {
                // Secant conductance i/u of a constant-power sink instead of its
                // negative tangent (current-injection style; keeps J an M-matrix).
                let (a, b) = prob.dev_nodes(k);
                let u = self.cur.v[a] - self.cur.v[b];
                g = if u > 0.0 { (pt.i / u).max(0.0) } else { 0.0 };
            }
            *gk = g;
        }
        for (c, ci) in self.cur.cin.iter().enumerate() {
            let mut g_in = ci.g_in;
            if secant && g_in < 0.0 {
                let (a, b) = (
                    prob.net.converters[c].input_pos_node,
                    prob.net.converters[c].input_neg_node,
                );
                let u = self.cur.v[a] - self.cur.v[b];
                g_in = if u > 0.0 { (ci.i / u).max(0.0) } else { 0.0 };
            }
            lin.set_conv_in(c, g_in);
            // Coupling, averaged like the output slope for a chattering converter
            // (the efficiency factor switches at V_set).
            let k = nc0 + c;
            let mut g_x = ci.g_x;
            let piece = self.cur.pts[k].piece;
            if self.switches[k] > p.max_switches_before_relax && self.other[k] != piece {
                let cv = &prob.net.converters[c];
                let uo = self.cur.v[cv.output_pos_node] - self.cur.v[cv.output_neg_node];
                let ui = self.cur.v[cv.input_pos_node] - self.cur.v[cv.input_neg_node];
                let g2 = prob.convs[c].input_power(self.other[k], uo).1 / ui;
                if g2.is_finite() {
                    g_x = 0.5 * (g_x + g2);
                }
            }
            lin.set_coupling(c, g_x);
        }
    }

    /// Newton-Raphson from `start` (full node vector); with `chord_first` the first step
    /// is a chord step on the factors already in `lin`. On success `self.cur` holds the
    /// accepted solution; returns the iteration count.
    fn run(
        &mut self,
        prob: &Problem,
        lin: &mut Linear,
        start: &[f64],
        secant: bool,
        chord_first: bool,
    ) -> Result<usize, Fail> {
        let p = prob.params;
        let ndev = prob.subs.len() + prob.tms.len() + prob.convs.len();
        self.cur.v.clear();
        self.cur.v.extend_from_slice(start);
        self.cur.v[prob.net.reference_node] = 0.0;
        self.switches.clear();
        self.switches.resize(ndev, 0);
        self.other.clear();
        self.other.resize(ndev, Piece::TrIdle);
        self.last_iterations = 0;
        self.factored_last_run = false;
        prob.evaluate(&mut self.cur);
        if !self.cur.valid {
            return Err(Fail::InvalidStart);
        }
        let mut stall = 0;
        let mut box_hits = 0;
        let mut late_switch = false;
        // Raw update of the previous iteration when it was a full step (else infinite).
        let mut prev_full_raw = f64::INFINITY;
        // Summed raw updates since the last factorisation while a chord step may follow
        // (see `SolverParameters::chord_steps`).
        let mut chord_drift: Option<f64> = (chord_first && p.chord_steps && !secant).then_some(0.0);
        let r = prob.net.reference_node;
        for it in 1..=p.max_iterations {
            self.last_iterations = it;
            let chord = chord_drift.is_some() && {
                self.newton_rhs(r);
                lin.solve_factored(&mut self.d).is_ok()
            };
            if chord {
                self.chord_steps += 1;
            } else {
                self.factored_steps += 1;
                self.factored_last_run = true;
                chord_drift = None;
                self.set_jacobian(prob, lin, secant);
                self.newton_rhs(r);
                lin.solve(&mut self.d).map_err(|_| Fail::Singular)?;
            }
            // Factors of this run belong to this network (a chord step on the previous
            // solve's factors does not).
            let step_g = (p.implicit_residual && self.factored_last_run).then(|| lin.device_g());

            let raw = max_abs(&self.d, 0.0);
            let vscale = max_abs(&self.cur.v, 1.0);
            let max_step = p.max_step_rel * prob.v_ref;
            let mut alpha = if raw > max_step { max_step / raw } else { 1.0 };
            alpha = self.dead_zone_cap(prob, alpha);
            let use_ls = it >= p.line_search_from_iteration
                || raw > p.line_search_large_step_rel * prob.v_ref;
            self.trial_at(prob, alpha, step_g);
            if self.trial.out_of_box {
                box_hits += 1;
                if box_hits >= p.box_exit_limit {
                    return Err(Fail::Diverged);
                }
            } else {
                box_hits = 0;
            }
            // Acceptance: Armijo on the squared residual in line-search mode; in secant
            // mode only validity (the secant iteration may have to climb a residual hill
            // between a kink and the solution, which a descent test would refuse).
            let m0 = self.cur.merit;
            let accept = |alpha: f64, t: &Eval| {
                t.valid
                    && (secant
                        || !use_ls
                        || t.merit <= (1.0 - 2.0 * p.line_search_armijo * alpha) * m0)
            };
            let mut full_step = alpha == 1.0;
            if !accept(alpha, &self.trial) {
                full_step = false;
                let mut best = (self.trial.merit, alpha);
                while !accept(alpha, &self.trial) {
                    alpha *= p.line_search_shrink;
                    if alpha < p.line_search_min_step {
                        break;
                    }
                    self.trial_at(prob, alpha, step_g);
                    if self.trial.valid && self.trial.merit < best.0 {
                        best = (self.trial.merit, alpha);
                    }
                }
                if !accept(alpha, &self.trial) {
                    // No sufficient decrease: take the best valid trial (non-monotone).
                    if !best.0.is_finite() {
                        return Err(Fail::NoValidStep);
                    }
                    self.trial_at(prob, best.1, step_g);
                }
            }
            if self.trial.merit >= self.cur.merit {
                stall += 1;
            } else {
                stall = 0;
            }
            let mut switched = false;
            let devs = self.cur.pts[..ndev]
                .iter()
                .zip(&self.trial.pts[..ndev])
                .zip(&mut self.switches[..ndev])
                .zip(&mut self.other[..ndev]);
            for (((old, new), sw), other) in devs {
                if old.piece != new.piece {
                    *sw += 1;
                    *other = old.piece;
                    switched = true;
                }
            }
            std::mem::swap(&mut self.cur, &mut self.trial);
            if switched && it > 1 && !late_switch {
                late_switch = true;
                self.late_switch_runs += 1;
            }
            let tol_v = p.voltage_tolerance_rel * vscale;
            let q = raw / prev_full_raw;
            if self.cur.max_f <= p.kcl_tolerance_a {
                if raw <= tol_v {
                    return Ok(it);
                }
                // A-posteriori bound of the new iterate's error (see
                // `SolverParameters::contraction_estimate`).
                if p.contraction_estimate
                    && !secant
                    && full_step
                    && !switched
                    && q <= p.contraction_estimate_max_q
                    && raw * q / (1.0 - q) <= tol_v
                {
                    return Ok(it);
                }
            }
            prev_full_raw = if full_step && !switched {
                raw
            } else {
                f64::INFINITY
            };
            let chord_drift_max = p.chord_max_drift_rel * prob.v_ref;
            chord_drift = match chord_drift {
                _ if !p.chord_steps || secant || !full_step || switched => None,
                // A chord step that contracts too slowly: factor again.
                Some(_) if chord && !(q <= p.contraction_estimate_max_q) => None,
                // The first step, on the previous solve's factors, is followed by a
                // factorisation: stale factors contract too slowly for the KCL test.
                Some(_) if chord && it == 1 => None,
                drift => Some(drift.unwrap_or(0.0) + raw).filter(|&d| d <= chord_drift_max),
            };
            if stall >= p.stall_limit {
                return Err(Fail::Stalled);
            }
        }
        Err(Fail::MaxIterations)
    }
}

/// The linear networks whose solutions start Newton: sources behind resistances, plus
/// leakage, solved once.
///
/// The raised starts are for regeneration that the substations cannot take at the flat
/// start's voltages. From the flat start Newton can stop in a local minimum of the
/// residual norm that is not a solution: an inverter at its power limit (a
/// constant-power sink, whose current falls faster with voltage than the trains')
/// nearly balancing the regenerated power, while the solution lies higher, in the
/// trains' curtailment band or where another inverter starts to take current; from
/// above, the residual leads down to it.
#[derive(Debug, Clone, Copy, PartialEq)]
enum LinearStart {
    /// Substations as E behind Rs (ignoring the diodes), converter outputs on their droop
    /// line (V_set behind R_d, input sides omitted), trains as weak sources of `v_ref`.
    Flat,
    /// Raised: trains at the middle of their curtailment band (at `v_ref` without one);
    /// traction substations and converters open, MVDC stations as in `Flat`.
    Curtailment,
    /// Raised, as `Curtailment` but with the trains just above this voltage, the highest
    /// inversion threshold.
    Inversion(f64),
}

/// [`LinearStart::Inversion`]: relative margin above the highest inversion threshold.
const RAISED_INVERSION_MARGIN: f64 = 0.005;

/// Traction power-flow solver with reusable workspaces (one per thread).
///
/// In a simulation loop keep one solver and two solutions, and alternate them:
/// `solver.solve_into(&net, &trains, Some(&prev.node_voltages_v), &mut next)`, then
/// `std::mem::swap(&mut prev, &mut next)`. After the first steps nothing is allocated
/// (unless the network grows).
#[derive(Debug, Default)]
pub struct PowerFlowSolver {
    params: SolverParameters,
    lin: Linear,
    st: NewtonState,
    subs: Vec<SubModel>,
    tms: Vec<TrainModel>,
    convs: Vec<ConvModel>,
    /// Branch conductances of the current network.
    gb: Vec<f64>,
    /// Element terminals of the current network (a copy of the topology's).
    two: Vec<[u32; 2]>,
    /// Flat start of the current network (computed only when needed).
    flat: Vec<f64>,
    /// Raised start of the current network (computed only when needed).
    raised: Vec<f64>,
    lo_v: Vec<f64>,
    /// Result vectors being built (swapped with the output's when accepted).
    scratch: PowerFlowSolution,
}

/// Shape of a structured factorisation (see [`LinearSolverKind::Structured`]). A
/// factorisation costs O(`factor_entries`); on railway lines `factor_entries /
/// unknowns` and `max_fill_degree` stay bounded whatever the number of trains.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StructuredShape {
    pub unknowns: usize,
    /// Unknowns eliminated in ladder and chain sweeps (train nodes between two
    /// junctions; a chain: trains that return to the reference, one node each).
    pub ladder_unknowns: usize,
    /// Off-diagonal entries of the stored upper factor.
    pub factor_entries: usize,
    /// Largest number of fill neighbours of one pivot.
    pub max_fill_degree: usize,
}

/// Operating point of one substation, as reported (without its id).
struct SubPoint {
    voltage_v: f64,
    current_a: f64,
    source_power_w: f64,
    internal_loss_w: f64,
    returned_power_w: f64,
    inversion_loss_w: f64,
    state: SubstationState,
}

impl PowerFlowSolver {
    pub fn new(params: SolverParameters) -> Self {
        Self {
            params,
            ..Default::default()
        }
    }

    pub fn params(&self) -> &SolverParameters {
        &self.params
    }

    /// Number of linear solves that fell back from the structured LU to the pivoted LU
    /// (small pivot or too wide front) since the solver was created.
    pub fn linear_fallbacks(&self) -> usize {
        self.lin.fallbacks
    }

    /// Newton steps since the solver was created: (with a new factorisation, chord
    /// steps reusing the last one).
    pub fn newton_steps(&self) -> (u64, u64) {
        (self.st.factored_steps, self.st.chord_steps)
    }

    /// Statistics: Newton runs since the solver was created in which some device
    /// changed piece after the first iteration.
    pub fn late_switch_runs(&self) -> u64 {
        self.st.late_switch_runs
    }

    /// Number of structured analyses (element patterns not seen in the previous
    /// solve) since the solver was created.
    pub fn structured_analyses(&self) -> u64 {
        self.lin.structured.analyses
    }

    /// Statistics: those of the structured analyses that patched the one before
    /// (only the ladders next to the conductors that changed redone).
    pub fn structured_patched_analyses(&self) -> u64 {
        self.lin.structured.ladder_patches
    }

    /// Shape of the structured factorisation of the last solved network (zero when
    /// another linear solver is configured).
    pub fn structured_shape(&self) -> StructuredShape {
        let s = &self.lin.structured;
        StructuredShape {
            unknowns: s.unknowns(),
            ladder_unknowns: s.ladder_unknowns(),
            factor_entries: s.fill_entries(),
            max_fill_degree: s.max_fill_degree(),
        }
    }

    /// Solves the network with the given trains. `warm_start`: node voltages of a
    /// previous solution of a network with the same node numbering (e.g.
    /// `PowerFlowSolution::node_voltages_v`); its length must equal `node_count`.
    pub fn solve(
        &mut self,
        net: &Network,
        trains: &[TrainInjection],
        warm_start: Option<&[f64]>,
    ) -> Result<PowerFlowSolution, PowerFlowError> {
        let mut out = PowerFlowSolution::default();
        self.solve_into(net, trains, warm_start, &mut out)?;
        Ok(out)
    }

    /// Like [`solve`](Self::solve), writing the solution into `out` and reusing its
    /// vectors (and its id strings), so that a simulation loop allocates nothing. On
    /// error `out` is left unchanged.
    pub fn solve_into(
        &mut self,
        net: &Network,
        trains: &[TrainInjection],
        warm_start: Option<&[f64]>,
        out: &mut PowerFlowSolution,
    ) -> Result<(), PowerFlowError> {
        net.validate(trains)?;
        if let Some(w) = warm_start {
            if w.len() != net.node_count {
                return Err(PowerFlowError::WarmStartLength {
                    expected: net.node_count,
                    got: w.len(),
                });
            }
            if w.iter().any(|x| !x.is_finite()) {
                return Err(PowerFlowError::InvalidParameter {
                    what: "warm start".into(),
                    reason: "voltages must be finite".into(),
                });
            }
        }
        let params = self.params.clone();
        self.lin.prepare(net, trains, &params);
        self.gb.clear();
        self.gb.extend_from_slice(self.lin.branch_g());
        self.two.clear();
        self.two.extend_from_slice(&self.lin.topo.two);
        self.subs.clear();
        self.subs
            .extend(net.substations.iter().map(|s| SubModel::new(&s.kind)));
        self.convs.clear();
        self.convs.extend(net.converters.iter().map(ConvModel::new));
        let v_ref = reference_voltage(net, trains);
        let u_cap = voltage_cap(net, trains) * params.voltage_box_factor;
        let gb = std::mem::take(&mut self.gb);
        let two = std::mem::take(&mut self.two);
        let mut ctx = Ctx {
            net,
            trains,
            params: &params,
            gb: &gb,
            two: &two,
            v_ref,
            u_cap,
            total: 0,
        };
        let r = self.solve_ctx(&mut ctx, warm_start, out);
        self.gb = gb;
        self.two = two;
        r
    }

    fn solve_ctx(
        &mut self,
        ctx: &mut Ctx,
        warm_start: Option<&[f64]>,
        out: &mut PowerFlowSolution,
    ) -> Result<(), PowerFlowError> {
        // Full demand: Newton from the warm start, then from the flat start, then the
        // secant variant from the flat start (the flat start is computed only when the
        // warm start fails).
        let mut last_fail = Fail::MaxIterations;
        if let Some(w) = warm_start {
            let chord_first = ctx.params.chord_from_previous_solve && self.st.factored_last_run;
            match self.attempt_with(ctx, 1.0, w, false, chord_first) {
                Ok(it) => return self.build_solution(ctx, 1.0, false, it, out),
                Err(f) => last_fail = f,
            }
        }
        let mut flat = std::mem::take(&mut self.flat);
        let r = self
            .linear_start(ctx, LinearStart::Flat, &mut flat)
            .and_then(|()| self.solve_from_flat(ctx, &flat, last_fail, out));
        self.flat = flat;
        r
    }

    fn solve_from_flat(
        &mut self,
        ctx: &mut Ctx,
        flat: &[f64],
        mut last_fail: Fail,
        out: &mut PowerFlowSolution,
    ) -> Result<(), PowerFlowError> {
        let (trains, params) = (ctx.trains, ctx.params);
        for secant in [false, true] {
            match self.attempt(ctx, 1.0, flat, secant) {
                Ok(it) => return self.build_solution(ctx, 1.0, false, it, out),
                Err(f) => last_fail = f,
            }
        }
        let fail_err = |f: Fail, total: usize, max_f: f64| match f {
            Fail::Singular => PowerFlowError::SingularSystem,
            _ => PowerFlowError::NoConvergence {
                iterations: total,
                max_kcl_residual_a: max_f,
            },
        };
        let motoring = trains.iter().any(|t| t.requested_power_w > 0.0);
        if !motoring {
            return match self.attempt_from_raised(ctx, 1.0) {
                Ok(it) => self.build_solution(ctx, 1.0, false, it, out),
                Err(_) => Err(fail_err(last_fail, ctx.total, self.st.cur.max_f)),
            };
        }

        // Continuation on a common scale of all motoring demands, from zero up, each
        // step warm-started from the last feasible one; the step doubles after a success
        // and halves after a failure. Reaching 1 means the direct attempt only missed the
        // physical branch; stopping short is a voltage collapse, and the last feasible
        // scale is the served fraction (domain.md section 3: scale the demands until a
        // solution exists, report the unserved power).
        let mut lo_it = match self
            .attempt(ctx, 0.0, flat, false)
            .or_else(|_| self.attempt(ctx, 0.0, flat, true))
            .or_else(|_| self.attempt_from_raised(ctx, 0.0))
        {
            Ok(it) => it,
            Err(f) => return Err(fail_err(f, ctx.total, self.st.cur.max_f)),
        };
        let mut lo_v = std::mem::take(&mut self.lo_v);
        lo_v.clear();
        lo_v.extend_from_slice(&self.st.cur.v);
        let mut lo = 0.0f64;
        let mut h = params.continuation_initial_step;
        let mut steps = 0;
        while lo < 1.0
            && h >= params.collapse_fraction_tolerance
            && steps < params.max_continuation_steps
        {
            steps += 1;
            let lam = (lo + h).min(1.0);
            let r = self
                .attempt(ctx, lam, &lo_v, false)
                .or_else(|_| self.attempt(ctx, lam, &lo_v, true));
            match r {
                Ok(it) => {
                    lo = lam;
                    lo_it = it;
                    lo_v.clear();
                    lo_v.extend_from_slice(&self.st.cur.v);
                    h *= 2.0;
                }
                Err(_) => h *= 0.5,
            }
        }
        // Re-establish the accepted state at `lo`.
        self.set_scale(trains, lo);
        self.st.cur.v.clear();
        self.st.cur.v.extend_from_slice(&lo_v);
        self.lo_v = lo_v;
        let prob = ctx.problem(&self.subs, &self.tms, &self.convs);
        prob.evaluate(&mut self.st.cur);
        self.build_solution(ctx, lo, lo < 1.0, lo_it, out)
    }

    /// One Newton attempt with motoring demands scaled by `scale`.
    fn attempt(
        &mut self,
        ctx: &mut Ctx,
        scale: f64,
        start: &[f64],
        secant: bool,
    ) -> Result<usize, Fail> {
        self.attempt_with(ctx, scale, start, secant, false)
    }

    /// [`Self::attempt`], beginning with a chord step on the factors in `Linear` when
    /// `chord_first` (see `SolverParameters::chord_from_previous_solve`).
    fn attempt_with(
        &mut self,
        ctx: &mut Ctx,
        scale: f64,
        start: &[f64],
        secant: bool,
        chord_first: bool,
    ) -> Result<usize, Fail> {
        self.set_scale(ctx.trains, scale);
        let prob = ctx.problem(&self.subs, &self.tms, &self.convs);
        let r = self
            .st
            .run(&prob, &mut self.lin, start, secant, chord_first);
        ctx.total += self.st.last_iterations;
        r
    }

    /// Train models with motoring demands scaled by `scale`.
    fn set_scale(&mut self, trains: &[TrainInjection], scale: f64) {
        self.tms.clear();
        self.tms.extend(trains.iter().map(|t| TrainModel {
            p: if t.requested_power_w > 0.0 {
                t.requested_power_w * scale
            } else {
                t.requested_power_w
            },
            limits: t.limits,
        }));
    }

    /// Newton, then the secant variant, with motoring demands scaled by `scale`, from
    /// the raised starts (see [`LinearStart`]): the curtailment start, then, when there
    /// are inverters, the inversion start.
    fn attempt_from_raised(&mut self, ctx: &mut Ctx, scale: f64) -> Result<usize, Fail> {
        let highest_inversion_v = ctx
            .net
            .substations
            .iter()
            .filter_map(|s| match s.kind {
                SubstationKind::Reversible {
                    inversion_threshold_v,
                    ..
                } => Some(inversion_threshold_v),
                _ => None,
            })
            .reduce(f64::max);
        let mut start = std::mem::take(&mut self.raised);
        let mut r = self.attempt_from_level(ctx, scale, LinearStart::Curtailment, &mut start);
        if let (Err(_), Some(u)) = (&r, highest_inversion_v) {
            r = self.attempt_from_level(ctx, scale, LinearStart::Inversion(u), &mut start);
        }
        self.raised = start;
        r
    }

    fn attempt_from_level(
        &mut self,
        ctx: &mut Ctx,
        scale: f64,
        level: LinearStart,
        start: &mut Vec<f64>,
    ) -> Result<usize, Fail> {
        self.linear_start(ctx, level, start)
            .map_err(|_| Fail::Singular)?;
        self.attempt(ctx, scale, start, false)
            .or_else(|_| self.attempt(ctx, scale, start, true))
    }

    /// The start `kind` (see [`LinearStart`]), written into `start` (one entry per node).
    fn linear_start(
        &mut self,
        ctx: &Ctx,
        kind: LinearStart,
        start: &mut Vec<f64>,
    ) -> Result<(), PowerFlowError> {
        let (net, trains, params, v_ref) = (ctx.net, ctx.trains, ctx.params, ctx.v_ref);
        start.clear();
        start.resize(net.node_count, 0.0);
        let r = net.reference_node;
        // Source current `c` from `neg` into `pos`.
        let mut inject = |pos: usize, neg: usize, c: f64| {
            if pos != r {
                start[pos] += c;
            }
            if neg != r {
                start[neg] -= c;
            }
        };
        let raised = kind != LinearStart::Flat;
        let (ns, nt) = (net.substations.len(), trains.len());
        let lin = &mut self.lin;
        for (k, s) in net.substations.iter().enumerate() {
            let mvdc = matches!(s.kind, SubstationKind::Bidirectional { .. });
            let g = if raised && !mvdc {
                0.0
            } else {
                1.0 / s.kind.internal_resistance_ohm()
            };
            if g > 0.0 {
                inject(s.pos_node, s.neg_node, s.kind.no_load_v() * g);
            }
            lin.set_device(k, g);
        }
        let gt = 1.0 / params.flat_start_train_resistance_ohm;
        for (k, t) in trains.iter().enumerate() {
            let l = &t.limits;
            let u = match kind {
                LinearStart::Curtailment if l.has_regen_curtailment() => {
                    0.5 * (l.regen_curtail_start_v + l.regen_curtail_end_v)
                }
                LinearStart::Flat | LinearStart::Curtailment => v_ref,
                LinearStart::Inversion(u) => u * (1.0 + RAISED_INVERSION_MARGIN),
            };
            inject(t.pos_node, t.neg_node, u * gt);
            lin.set_device(ns + k, gt);
        }
        for (k, c) in net.converters.iter().enumerate() {
            let g = if raised {
                0.0
            } else {
                inject(
                    c.output_pos_node,
                    c.output_neg_node,
                    c.set_point_v / c.droop_ohm,
                );
                1.0 / c.droop_ohm
            };
            lin.set_device(ns + nt + k, g);
            lin.set_conv_in(k, 0.0);
            lin.set_coupling(k, 0.0);
        }
        lin.solve(start).map_err(|_| PowerFlowError::SingularSystem)
    }

    /// Operating point of substation `k` at the accepted iterate.
    fn sub_point(&self, net: &Network, k: usize) -> SubPoint {
        let (s, m) = (&net.substations[k], &self.subs[k]);
        let v = &self.st.cur.v;
        let u = v[s.pos_node] - v[s.neg_node];
        let pt = self.st.cur.pts[k];
        let current_a = -pt.i;
        let internal_loss_w = current_a * current_a * m.rs;
        let (state, source_power_w, returned_power_w, inversion_loss_w) = match pt.piece {
            Piece::SubConducting => (SubstationState::Conducting, m.e * current_a, 0.0, 0.0),
            Piece::SubInverting | Piece::SubAtLimit => {
                // DC power behind Rs: (u - I Rs) I.
                let pdc = u * pt.i - internal_loss_w;
                let st = if pt.piece == Piece::SubAtLimit {
                    SubstationState::AtLimit
                } else {
                    SubstationState::Inverting
                };
                (st, 0.0, m.eta * pdc, (1.0 - m.eta) * pdc)
            }
            _ => (SubstationState::Blocked, 0.0, 0.0, 0.0),
        };
        SubPoint {
            voltage_v: u,
            current_a,
            source_power_w,
            internal_loss_w,
            returned_power_w,
            inversion_loss_w,
            state,
        }
    }

    /// Operating point of train `k` at the accepted iterate.
    fn train_point(&self, trains: &[TrainInjection], ns: usize, k: usize) -> TrainResult {
        let (t, m) = (&trains[k], &self.tms[k]);
        let v = &self.st.cur.v;
        let u = v[t.pos_node] - v[t.neg_node];
        let pt = self.st.cur.pts[ns + k];
        let delivered = u * pt.i;
        let curtailed_power_w = m.curtailed_w(pt.piece, u, pt.i);
        let unserved_power_w = if t.requested_power_w > 0.0 {
            (t.requested_power_w - delivered).max(0.0)
        } else {
            0.0
        };
        let state = match pt.piece {
            Piece::TrFull => TrainState::Motoring,
            Piece::TrDerated => TrainState::Derated,
            Piece::TrCutOff => TrainState::CutOff,
            Piece::TrCurrentLimited => TrainState::CurrentLimited,
            Piece::RgFull => TrainState::Regenerating,
            Piece::RgCurtailed => TrainState::Curtailed,
            Piece::RgZero => TrainState::FullyCurtailed,
            _ => TrainState::Idle,
        };
        TrainResult {
            voltage_v: u,
            current_a: pt.i,
            requested_power_w: t.requested_power_w,
            delivered_power_w: delivered,
            curtailed_power_w,
            unserved_power_w,
            state,
        }
    }

    /// Operating point of converter `k` at the accepted iterate (id left empty).
    fn conv_point(&self, net: &Network, ns: usize, nt: usize, k: usize) -> ConverterResult {
        let (c, m) = (&net.converters[k], &self.convs[k]);
        let e = &self.st.cur;
        let v = &e.v;
        let pt = e.pts[ns + nt + k];
        let ci = e.cin[k];
        let uo = v[c.output_pos_node] - v[c.output_neg_node];
        let ui = v[c.input_pos_node] - v[c.input_neg_node];
        let output_power_w = -uo * pt.i;
        let input_power_w = m.input_power(pt.piece, uo).0;
        let loss_w = input_power_w - output_power_w;
        let state = match pt.piece {
            Piece::CvFeedLimit | Piece::CvReturnLimit => ConverterState::AtLimit,
            Piece::CvReturn => ConverterState::Inverting,
            _ => ConverterState::Conducting,
        };
        ConverterResult {
            id: String::new(),
            input_voltage_v: ui,
            input_current_a: ci.i,
            input_power_w,
            output_voltage_v: uo,
            output_current_a: -pt.i,
            output_power_w,
            loss_w,
            state,
        }
    }

    /// Checks the accepted iterate (KCL, validity, power balance) and writes the
    /// solution into `out` (only when every check passes). Per-element results are
    /// built once, in scratch vectors that are then swapped with `out`'s.
    fn build_solution(
        &mut self,
        ctx: &Ctx,
        served_fraction: f64,
        voltage_collapse: bool,
        iterations: usize,
        out: &mut PowerFlowSolution,
    ) -> Result<(), PowerFlowError> {
        let mut sc = std::mem::take(&mut self.scratch);
        let r = self.build_into(ctx, served_fraction, voltage_collapse, iterations, &mut sc);
        if r.is_ok() {
            std::mem::swap(&mut out.branch_currents_a, &mut sc.branch_currents_a);
            std::mem::swap(&mut out.substations, &mut sc.substations);
            std::mem::swap(&mut out.trains, &mut sc.trains);
            std::mem::swap(&mut out.converters, &mut sc.converters);
            out.node_voltages_v.clear();
            out.node_voltages_v.extend_from_slice(&self.st.cur.v);
            out.converter_loss_w = sc.converter_loss_w;
            out.conductor_loss_w = sc.conductor_loss_w;
            out.substation_internal_loss_w = sc.substation_internal_loss_w;
            out.inversion_loss_w = sc.inversion_loss_w;
            out.returned_power_w = sc.returned_power_w;
            out.leakage_loss_w = sc.leakage_loss_w;
            out.rectifier_source_power_w = sc.rectifier_source_power_w;
            out.regen_delivered_w = sc.regen_delivered_w;
            out.traction_consumed_w = sc.traction_consumed_w;
            out.curtailed_power_w = sc.curtailed_power_w;
            out.unserved_power_w = sc.unserved_power_w;
            out.served_fraction = sc.served_fraction;
            out.voltage_collapse = sc.voltage_collapse;
            out.iterations = sc.iterations;
            out.total_iterations = sc.total_iterations;
            out.max_kcl_residual_a = sc.max_kcl_residual_a;
            out.balance = sc.balance;
            out.linear_solver = sc.linear_solver;
        }
        self.scratch = sc;
        r
    }

    /// Fills `sc` (all but the node voltages) from the accepted iterate.
    fn build_into(
        &self,
        ctx: &Ctx,
        served_fraction: f64,
        voltage_collapse: bool,
        iterations: usize,
        sc: &mut PowerFlowSolution,
    ) -> Result<(), PowerFlowError> {
        let (net, trains, params) = (ctx.net, ctx.trains, ctx.params);
        let total_iterations = ctx.total;
        let e = &self.st.cur;
        let v = &e.v;
        if e.max_f > params.kcl_tolerance_a.max(1e-6) || !e.valid {
            return Err(PowerFlowError::NoConvergence {
                iterations: total_iterations,
                max_kcl_residual_a: e.max_f,
            });
        }
        // The losses in four lanes (no long chain of dependent additions), branch `k`
        // into lane `k mod 4`; by chunks of four, so that the lanes stay in registers.
        let mut closs = [0.0f64; 4];
        let nb = net.branches.len().min(ctx.gb.len());
        let (branches, gb) = (&net.branches[..nb], &ctx.gb[..nb]);
        sc.branch_currents_a.clear();
        sc.branch_currents_a.resize(nb, 0.0);
        let branch = |lane: &mut f64, b: &Branch, g: f64, i: &mut f64| {
            let dv = v[b.from] - v[b.to];
            *lane += dv * dv * g;
            *i = dv * g;
        };
        let currents = sc.branch_currents_a.chunks_exact_mut(4);
        for ((b, g), i) in branches
            .chunks_exact(4)
            .zip(gb.chunks_exact(4))
            .zip(currents)
        {
            for j in 0..4 {
                branch(&mut closs[j], &b[j], g[j], &mut i[j]);
            }
        }
        let tail = nb - nb % 4;
        let rest = branches[tail..].iter().zip(&gb[tail..]);
        for (j, ((b, &g), i)) in rest.zip(&mut sc.branch_currents_a[tail..]).enumerate() {
            branch(&mut closs[j], b, g, i);
        }
        let conductor_loss_w = (closs[0] + closs[1]) + (closs[2] + closs[3]);
        let r = net.reference_node;
        let vr = v.get(r).copied().unwrap_or(0.0);
        let leakage_loss_w = params.leakage_conductance_s * (sum_sq(v) - vr * vr);

        let (ns, nt, nc) = (net.substations.len(), trains.len(), net.converters.len());
        let (mut src, mut internal, mut inv_loss, mut returned) = (0.0, 0.0, 0.0, 0.0);
        sc.substations.truncate(ns);
        for (k, s) in net.substations.iter().enumerate() {
            let p = self.sub_point(net, k);
            src += p.source_power_w;
            internal += p.internal_loss_w;
            inv_loss += p.inversion_loss_w;
            returned += p.returned_power_w;
            let mut id = sc
                .substations
                .get_mut(k)
                .map(|r| std::mem::take(&mut r.id))
                .unwrap_or_default();
            id.clone_from(&s.id);
            let res = SubstationResult {
                id,
                voltage_v: p.voltage_v,
                current_a: p.current_a,
                power_w: p.voltage_v * p.current_a,
                source_power_w: p.source_power_w,
                internal_loss_w: p.internal_loss_w,
                returned_power_w: p.returned_power_w,
                inversion_loss_w: p.inversion_loss_w,
                state: p.state,
            };
            match sc.substations.get_mut(k) {
                Some(slot) => *slot = res,
                None => sc.substations.push(res),
            }
        }
        let (mut regen, mut traction, mut curtailed, mut unserved) = (0.0, 0.0, 0.0, 0.0);
        sc.trains.clear();
        for k in 0..nt {
            let p = self.train_point(trains, ns, k);
            if p.delivered_power_w >= 0.0 {
                traction += p.delivered_power_w;
            } else {
                regen -= p.delivered_power_w;
            }
            curtailed += p.curtailed_power_w;
            unserved += p.unserved_power_w;
            sc.trains.push(p);
        }
        let mut conv_loss = 0.0;
        sc.converters.truncate(nc);
        for (k, c) in net.converters.iter().enumerate() {
            let mut res = self.conv_point(net, ns, nt, k);
            conv_loss += res.loss_w;
            let mut id = sc
                .converters
                .get_mut(k)
                .map(|r| std::mem::take(&mut r.id))
                .unwrap_or_default();
            id.clone_from(&c.id);
            res.id = id;
            match sc.converters.get_mut(k) {
                Some(slot) => *slot = res,
                None => sc.converters.push(res),
            }
        }

        let supply_w = src + regen;
        let demand_w = traction
            + conductor_loss_w
            + internal
            + inv_loss
            + returned
            + leakage_loss_w
            + conv_loss;
        // Relative to the gross power of the step: with every substation blocked the net
        // supply is only the leakage, while megawatts are burned on board.
        let gross = (supply_w.max(demand_w) + curtailed).max(1.0);
        // Tellegen: demand - supply = sum_i V_i f_i exactly, f the remaining KCL
        // residuals. Their power (up to kcl_tolerance_a * sum |V|, milliwatts at MVDC
        // voltages) is reported apart, so the check measures the bookkeeping alone.
        let residual_power_w = dot(v, &e.f);
        let relative_error = (supply_w - demand_w + residual_power_w).abs() / gross;
        if relative_error > params.balance_tolerance_rel {
            return Err(PowerFlowError::BalanceMismatch {
                supply_w,
                demand_w,
                relative_error,
            });
        }
        sc.converter_loss_w = conv_loss;
        sc.conductor_loss_w = conductor_loss_w;
        sc.substation_internal_loss_w = internal;
        sc.inversion_loss_w = inv_loss;
        sc.returned_power_w = returned;
        sc.leakage_loss_w = leakage_loss_w;
        sc.rectifier_source_power_w = src;
        sc.regen_delivered_w = regen;
        sc.traction_consumed_w = traction;
        sc.curtailed_power_w = curtailed;
        sc.unserved_power_w = unserved;
        sc.served_fraction = served_fraction;
        sc.voltage_collapse = voltage_collapse;
        sc.iterations = iterations;
        sc.total_iterations = total_iterations;
        sc.max_kcl_residual_a = e.max_f;
        sc.balance = PowerBalance {
            supply_w,
            demand_w,
            residual_power_w,
            relative_error,
        };
        sc.linear_solver = self.lin.last_used;
        Ok(())
    }
}

/// Per-solve context shared by all Newton attempts.
struct Ctx<'a> {
    net: &'a Network,
    trains: &'a [TrainInjection],
    params: &'a SolverParameters,
    /// Branch conductances `1 / R`.
    gb: &'a [f64],
    /// Element terminals (see `Problem::two`).
    two: &'a [[u32; 2]],
    v_ref: f64,
    u_cap: f64,
    /// Newton iterations of all attempts so far.
    total: usize,
}

impl<'a> Ctx<'a> {
    fn problem<'b>(
        &'b self,
        subs: &'b [SubModel],
        tms: &'b [TrainModel],
        convs: &'b [ConvModel],
    ) -> Problem<'b> {
        Problem {
            net: self.net,
            subs,
            tms,
            convs,
            params: self.params,
            gb: self.gb,
            two: self.two,
            v_ref: self.v_ref,
            u_cap: self.u_cap,
        }
    }
}

/// Largest source voltage a device can see: substation no-load and inversion
/// thresholds, converter set points, trains' regeneration curtailment end. Infinite when a regenerating
/// train has no curtailment (nothing then bounds the voltage).
fn voltage_cap(net: &Network, trains: &[TrainInjection]) -> f64 {
    let mut cap: f64 = 0.0;
    for s in &net.substations {
        cap = cap.max(s.kind.no_load_v());
        if let SubstationKind::Reversible {
            inversion_threshold_v,
            ..
        } = s.kind
        {
            cap = cap.max(inversion_threshold_v);
        }
    }
    for c in &net.converters {
        cap = cap.max(c.set_point_v);
    }
    for t in trains {
        if t.requested_power_w < 0.0 {
            if !t.limits.has_regen_curtailment() {
                return f64::INFINITY;
            }
            cap = cap.max(t.limits.regen_curtail_end_v);
        }
        cap = cap.max(t.limits.traction_full_v);
    }
    if cap > 0.0 { cap } else { f64::INFINITY }
}

/// Voltage scale of the problem: mean of the substation no-load voltages and converter
/// set points; without either
/// the trains' regen curtailment start or full-traction voltage; else 1 V.
fn reference_voltage(net: &Network, trains: &[TrainInjection]) -> f64 {
    let n = net.substations.len() + net.converters.len();
    if n > 0 {
        let sum: f64 = net
            .substations
            .iter()
            .map(|s| s.kind.no_load_v())
            .sum::<f64>()
            + net.converters.iter().map(|c| c.set_point_v).sum::<f64>();
        return sum / n as f64;
    }
    trains
        .iter()
        .map(|t| {
            if t.limits.has_regen_curtailment() {
                t.limits.regen_curtail_start_v
            } else {
                t.limits.traction_full_v
            }
        })
        .fold(0.0f64, f64::max)
        .max(1.0)
}

/// One-shot solve with a fresh solver.
pub fn solve(
    net: &Network,
    trains: &[TrainInjection],
    params: &SolverParameters,
    warm_start: Option<&[f64]>,
) -> Result<PowerFlowSolution, PowerFlowError> {
    PowerFlowSolver::new(params.clone()).solve(net, trains, warm_start)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::powerflow::TrainElectricalLimits;

    /// A structured step whose diagonal pivot vanishes is solved by the pivoted LU, from
    /// the original right-hand side.
    #[test]
    fn small_pivot_falls_back_to_pivoted_lu() {
        let mut net = Network::new(3, 0);
        net.add_branch(1, 2, 1.0);
        let limits = TrainElectricalLimits::constant_power();
        let trains = [1, 2].map(|node| TrainInjection {
            pos_node: node,
            neg_node: 0,
            requested_power_w: 1e6,
            limits,
        });
        let params = SolverParameters {
            leakage_conductance_s: 0.0,
            ..Default::default()
        };
        let mut lin = Linear::default();
        lin.prepare(&net, &trains, &params);
        // J = [[1 - 1, -1], [-1, 1 - 1]]: regular, but needs a row exchange.
        lin.set_device(0, -1.0);
        lin.set_device(1, -1.0);
        let mut b = vec![0.0, 1.0, 2.0];
        lin.solve(&mut b).unwrap();
        assert_eq!(b, [0.0, -2.0, -1.0]);
        assert_eq!(lin.last_used, LinearSolverKind::Dense);
        assert_eq!(lin.fallbacks, 1);
        // The next regular step is structured again.
        lin.set_device(0, 1.0);
        lin.set_device(1, 1.0);
        let mut b = vec![0.0, 1.0, 2.0];
        lin.solve(&mut b).unwrap();
        assert_eq!(lin.last_used, LinearSolverKind::Structured);
        assert!((b[1] - 4.0 / 3.0).abs() < 1e-14 && (b[2] - 5.0 / 3.0).abs() < 1e-14);
    }
}
