//! Structure-exploiting sparse LU for the Newton step (the default linear solver).
//!
//! A railway network is a few long chains (contact line and rail of each track) joined
//! at junctions (substation busbars, bonded rails, paralleling posts, MVDC nodes);
//! trains couple a contact node with a rail node, so between two junctions the two
//! chains of a track form a *ladder*: pairs (contact, rail) joined by a train, each pair
//! linked to the next by a contact and a rail conductor. Where the trains return to the
//! reference instead (an ideal return: one node per train), the contact nodes between
//! two junctions form a *chain*, swept like a ladder with scalar pivots. The matrix is
//! eliminated in an order computed in O(nodes) per pattern, without a general ordering
//! library:
//!
//! - a node is *interior* when exactly two conductors and at least one train meet
//!   there and no substation or converter is connected (a contact or rail node at a
//!   train); every other node is a *junction* (the reference node is a junction whose
//!   entries are dropped). A chain node without a train (the rail at a paralleling
//!   post, the contact line at a cross-bond) is a junction, so that the trains between
//!   two fixed points always form a ladder;
//! - junctions are visited breadth first. Before a junction is eliminated, everything
//!   interior next to it is: a ladder (recognised by walking both chains from the
//!   junction) by a 2x2-block sweep whose state stays in registers, which leaves a 4x4
//!   Schur complement on the ladder's four end junctions (a chain: a scalar sweep, a
//!   2x2 Schur complement on its two); any other group of interior nodes node by node,
//!   breadth first. The far junctions join the queue;
//! - node-by-node pivots (junctions, irregular groups) of a symmetric matrix (no
//!   converter couplings: the usual case) run on its *envelope* in that order: row k of
//!   the upper factor holds columns k up to the furthest column any row up to k
//!   reaches, as one contiguous slice (a variable-band LDL^T; fill never leaves the
//!   envelope, so it follows from the stamps without a symbolic factorisation). The
//!   breadth-first order along a line makes the envelope exactly the fill (each pivot's
//!   neighbours are the next few steps: on the reference line 103 junctions, 5 on
//!   average), so the kernel does the same arithmetic as a sparse elimination without
//!   its indirection; the ladders are eliminated first and add their Schur complements
//!   to it. A non-symmetric matrix works on a small dense *front* of at most [`CAP`]
//!   slots with the fill tracked exactly by bitmasks, so a pivot touches only its fill
//!   neighbours. Along a line either holds the junctions of the two substations at
//!   either end of a section, whatever the train positions, so a factorisation costs
//!   O(nodes). An envelope row or a front wider than [`CAP`] makes the analysis fail
//!   and the caller falls back to the general pivoted LU.
//!
//! The analysis is redone only when the element terminals change (trains passing each
//! other or a substation) and costs a few linear passes. The numeric phase performs
//! the forward substitution on the fly (on the front it assembles each element when
//! its first terminal is eliminated); the lower factor is stored only so that
//! [`StructuredLu::solve_factored`] can solve further right-hand sides.
//!
//! Pivoting: the Jacobian is structurally symmetric but may be numerically
//! non-symmetric (converter couplings, at junctions only) and indefinite
//! (constant-power traction, slope `-P/V^2`). Pivots are taken on the diagonal in the
//! analysed order; a pivot smaller than [`PIVOT_THRESHOLD`] times the largest entry of
//! its row or column (or zero, or not finite) aborts the factorisation and the caller
//! solves the step with the partially pivoted LU instead (see `solver.rs`).

/// Usable front slots (bits of a `u64` mask; slot [`TRASH`] absorbs reference entries).
pub(crate) const CAP: usize = 63;
/// Slot taking the entries of the reference node (written, never read).
const TRASH: u8 = 63;
/// Row stride of the dense front.
const STRIDE: usize = 64;
/// The dense front: `STRIDE` rows of `STRIDE` slots.
type Front64 = [[f64; STRIDE]; STRIDE];

/// Index of front slot `s` (masked, so that indexing a row needs no bounds check).
#[inline(always)]
fn sl(s: u8) -> usize {
    s as usize & (STRIDE - 1)
}
/// Sets `v` to `n` copies of `x`, reusing its storage (same result as `clear` then
/// `resize`, but the existing part is overwritten by a `fill`, usually a `memset`).
#[inline]
fn reset<T: Copy>(v: &mut Vec<T>, n: usize, x: T) {
    v.truncate(n);
    v.fill(x);
    v.resize(n, x);
}
/// Threshold pivoting: the diagonal pivot must be at least this fraction of the largest
/// off-diagonal entry of its row and column.
pub(crate) const PIVOT_THRESHOLD: f64 = 1e-2;
/// Marks a ladder in the item list.
const LADDER: u32 = 1 << 31;
/// No node / element.
const NONE: u32 = u32::MAX;

/// Element terminals of one linear system, in the solver's element order. Element `e`
/// of `two` stamps `g[e]` on (a,a) and (b,b) and `-g[e]` on (a,b) and (b,a); coupling `c`
/// (rows `ip`, `in`, columns `op`, `on`) stamps `g[two.len() + c]` with signs
/// (+, -, -, +) on (ip,op), (ip,on), (in,op), (in,on).
#[derive(Debug, Default, PartialEq)]
pub(crate) struct Topology {
    pub node_count: usize,
    pub reference: usize,
    pub two: Vec<[u32; 2]>,
    pub coupling: Vec<[u32; 4]>,
    /// `two[..branches]` are conductors (they define the chains).
    pub branches: usize,
    /// `two[free.0..free.1]` are devices that may sit inside a chain (trains); the
    /// terminals of every other non-branch element are junctions.
    pub free: (usize, usize),
}

/// Written out so that `clone_from` reuses the vectors (the derived one allocates new
/// ones: the cached analysis key is copied whenever the pattern changes).
impl Clone for Topology {
    fn clone(&self) -> Self {
        let mut t = Topology::default();
        t.clone_from(self);
        t
    }

    fn clone_from(&mut self, o: &Self) {
        self.node_count = o.node_count;
        self.reference = o.reference;
        self.two.clone_from(&o.two);
        self.coupling.clone_from(&o.coupling);
        self.branches = o.branches;
        self.free = o.free;
    }
}

impl Topology {
    pub fn clear(&mut self) {
        self.two.clear();
        self.coupling.clear();
    }
}

/// Why the structured factorisation did not produce a solution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum NeedPivoting {
    /// The analysed front is wider than [`CAP`].
    TooWide,
    /// A pivot failed the threshold test (or is zero / not finite).
    SmallPivot,
    /// [`StructuredLu::solve_factored`]: no factorisation of the current analysis
    /// succeeded (or the last one failed).
    NotFactored,
}

/// Assembly of a two-terminal element into the front.
#[derive(Debug, Clone, Copy)]
struct Asm2 {
    g: u32,
    sa: u8,
    sb: u8,
}

/// Assembly of a coupling into the front: slots of ip, in, op, on.
#[derive(Debug, Clone, Copy)]
struct AsmC {
    g: u32,
    s: [u8; 4],
}

/// A ladder: pairs `pairs[p0..p0 + n]` between the end junctions `ends` = (contact
/// side A, rail side A, contact side B, rail side B).
///
/// A *chain* is the one-conductor case: a run of contact nodes whose trains all return
/// to the reference (an ideal return, one node per train), between junctions A and B.
/// It is stored as a ladder whose rail ends are the reference (`ends` = (A, reference,
/// B, reference), whose entries every consumer drops) and whose pairs hold each node
/// twice, `gr` and `close[1]` being [`NONE`]; its sweep is scalar ([`chain_forward`]).
#[derive(Debug, Clone, Copy)]
struct Ladder {
    p0: u32,
    n: u32,
    ends: [u32; 4],
    /// Conductors from the last pair to B (contact, rail).
    close: [u32; 2],
    /// The conductor it was entered by: `find_ladders` meets the ladders in the order
    /// of their entries (see [`StructuredLu::patch_ladders`]).
    entry: u32,
    /// A chain of single nodes (see above), not a ladder of pairs.
    chain: bool,
}

impl Ladder {
    /// Unknowns per pair: two in a ladder, one in a chain.
    fn width(&self) -> usize {
        if self.chain { 1 } else { 2 }
    }
}

/// One pair of a ladder: nodes (contact-side, rail-side), the conductors from the
/// previous pair (or from A) and the train between them (in a chain: the node twice,
/// the conductor from the previous node, [`NONE`], the train to the reference).
#[derive(Debug, Clone, Copy)]
struct Pair {
    nodes: [u32; 2],
    gc: u32,
    gr: u32,
    t: u32,
}

/// Back-substitution data of a ladder pair: `z_k = v - W z_A + H z_{k+1}`.
#[derive(Debug, Clone, Copy, Default)]
struct PairFactor {
    v: [f64; 2],
    w: [f64; 4],
    h: [f64; 4],
}

/// Forward-substitution data of a ladder pair (for [`StructuredLu::solve_factored`]):
/// the inverse of its 2x2 block `mi` = (i11, i12, i22), its coupling `s` to the A
/// junctions and the conductors `gn` to the next pair (or B).
#[derive(Debug, Clone, Copy, Default)]
struct PairRhs {
    mi: [f64; 3],
    s: [f64; 4],
    gn: [f64; 2],
}

/// Junction levels kept by [`StructuredLu`] (`level_cache`). Regular-interval
/// timetables bring the same section occupancy back every headway: on the reference
/// study's peak hours 1,409 re-analyses had 292 distinct junction levels, and with 36
/// kept 79 % of the re-analyses find theirs (with 32, none; the whole day needs 40 for
/// its 82 %). An entry of the reference network takes about 9 KB.
const LEVEL_CACHE_ENTRIES: usize = 64;

/// One junction level on the envelope (see `StructuredLu::analyse_uncached`): its key
/// and what `junction_order`, `build_envelope` and `envelope_stamps` computed from it.
#[derive(Debug, Default)]
struct CachedLevel {
    hash: u64,
    key: Vec<u32>,
    items: Vec<u32>,
    var: Vec<u32>,
    env_row: Vec<u32>,
    env_asm: Vec<[u32; 4]>,
    env_lad: Vec<EnvLadder>,
}

/// FNV-1a over the key's words in four interleaved lanes, folded together with the
/// length (a lookup compares whole keys only on equal hashes). One lane would be a
/// chain of a multiplication per word: 20 % of an analysis on the reference network.
fn key_hash(key: &[u32]) -> u64 {
    const PRIME: u64 = 0x0100_0000_01b3;
    let step = |h: u64, w: u32| (h ^ u64::from(w)).wrapping_mul(PRIME);
    let chunks = key.chunks_exact(4);
    let tail = chunks.remainder();
    let mut lanes = [0xcbf2_9ce4_8422_2325u64; 4];
    for c in chunks {
        for (h, &w) in lanes.iter_mut().zip(c) {
            *h = step(*h, w);
        }
    }
    for (h, &w) in lanes.iter_mut().zip(tail) {
        *h = step(*h, w);
    }
    lanes
        .iter()
        .fold(step(0xcbf2_9ce4_8422_2325, key.len() as u32), |h, &l| {
            (h ^ l).wrapping_mul(PRIME)
        })
}

/// Structured sparse LU: cached analysis and numeric workspaces.
#[derive(Debug, Default)]
pub(crate) struct StructuredLu {
    /// Topology of the cached analysis.
    key: Topology,
    analysed: bool,
    too_wide: bool,
    // --- analysis scratch, per node ---
    ptr: Vec<u32>,
    adj: Vec<u32>,
    /// Incidences of each node (see [`NodeInfo`]).
    node: Vec<NodeInfo>,
    /// Exactly the ladder nodes between analyses (`junction_order` marks the nodes it
    /// orders, then clears them again).
    visited: Vec<bool>,
    ladder_done: Vec<bool>,
    /// Ladders at each node (CSR), for the junction-level order.
    lptr: Vec<u32>,
    ladj: Vec<u32>,
    /// Key of the cached junction level (see `analyse_uncached`) and its outcome.
    rkey: Vec<u32>,
    rkey_scratch: Vec<u32>,
    /// Index in `rkey` of the separator after the junction-level elements.
    rkey_sep: usize,
    junction_level_ok: Option<bool>,
    /// The junction levels on the envelope analysed last, least recently used first.
    /// A junction level is a function of its key (`rkey`) alone, so a level found
    /// here is the one a new analysis would compute, bit for bit.
    level_cache: Vec<CachedLevel>,
    jqueue: Vec<u32>,
    /// Item of each node.
    pos: Vec<u32>,
    slot_of: Vec<u8>,
    /// Junction-level elements sorted by the item of their first eliminated terminal.
    bucket: Vec<[u32; 3]>,
    bstart: Vec<u32>,
    cpl_steps: Vec<(u32, u32)>,
    /// Item of the first eliminated terminal of each junction-level element.
    efirst: Vec<u32>,
    /// Junction-level elements (g index, a, b), from `rkey`.
    elems: Vec<[u32; 3]>,
    // --- analysis result ---
    /// Elimination items in order: a scalar step index, or `LADDER | ladder index`.
    items: Vec<u32>,
    /// Scalar step k eliminates node `var[k]` in front slot `piv[k]`.
    var: Vec<u32>,
    piv: Vec<u8>,
    /// Fill neighbours of step k: `nbr_slot/nbr_var[nbr_off[k]..nbr_off[k + 1]]`.
    nbr_off: Vec<u32>,
    nbr_slot: Vec<u8>,
    nbr_var: Vec<u32>,
    /// Elements assembled at step k.
    asm_off: Vec<u32>,
    asm: Vec<Asm2>,
    cpl_off: Vec<u32>,
    cpl: Vec<AsmC>,
    ladders: Vec<Ladder>,
    pairs: Vec<Pair>,
    /// Front slots of each ladder's ends (junction level).
    ladder_slots: Vec<[u8; 4]>,
    // --- numeric ---
    front: Vec<[f64; STRIDE]>,
    /// Upper factor of the scalar steps (pivot row over its fill neighbours), laid out
    /// like `nbr_*`.
    upper: Vec<f64>,
    /// Lower factor of the scalar steps (pivot column over the pivot), like `upper`.
    lower: Vec<f64>,
    inv_piv: Vec<f64>,
    pair_factors: Vec<PairFactor>,
    pair_rhs: Vec<PairRhs>,
    // --- envelope: the scalar steps of a symmetric matrix in variable-band form ---
    /// The envelope was built for the current analysis (symmetric pattern, every
    /// junction-level entry inside it).
    env_ok: bool,
    /// Row k (scalar step k) is `env[env_row[k]..env_row[k + 1]]`: columns k up to the
    /// last one any step up to k reaches (so that a pivot's Schur update of each later
    /// row of its neighbourhood is one contiguous slice), the diagonal first. The entry
    /// after the last row absorbs the reference's stamps (written, never read).
    env_row: Vec<u32>,
    /// Scalar step of each node ([`NONE`] for ladder nodes and the reference).
    env_pos: Vec<u32>,
    /// Junction-level stamps: conductance index, offsets of (a, a), (b, b), (a, b).
    env_asm: Vec<[u32; 4]>,
    /// Offsets of each ladder's Schur complement (see [`EnvLadder`]).
    env_lad: Vec<EnvLadder>,
    /// Numeric envelope: the upper factor after a factorisation (pivot row over its
    /// neighbours, the diagonal without the leakage).
    env: Vec<f64>,
    /// Lower factor (the pivot row scaled by the inverse pivot), laid out like `env`.
    env_l: Vec<f64>,
    /// Right-hand side of the scalar steps, in step order.
    env_b: Vec<f64>,
    /// The factors hold a successful factorisation of the current analysis.
    factored: bool,
    /// Statistics: analyses performed (not cached).
    pub analyses: u64,
    /// Statistics: analyses whose junction level came from the cache.
    pub junction_levels_reused: u64,
    /// Statistics: analyses that patched the last one's ladders (`patch_ladders`), and
    /// those of them that patched the junction level's key too.
    pub ladder_patches: u64,
    pub level_keys_patched: u64,
    // --- `patch_ladders` scratch ---
    /// Conductors whose terminals changed.
    changed: Vec<u32>,
    /// (node, conductor, added) for each terminal a changed conductor left or joined.
    incidence_changes: Vec<(u32, u32, bool)>,
    /// Nodes at a changed conductor, then the nodes whose ladders are looked for again.
    region: Vec<u32>,
    /// Per node: the patch (`patch_gen`) that put it in the region, and the one that
    /// took it out of a ladder.
    region_gen: Vec<u32>,
    was_gen: Vec<u32>,
    patch_gen: u32,
    /// Per node: the entry of its ladder ([`NONE`] outside ladders).
    ladder_of: Vec<u32>,
    /// Entries of the ladders a patch takes out.
    gone: Vec<u32>,
    /// Entry candidates of the region's ladders.
    entries: Vec<u32>,
    patch_ladders: Vec<Ladder>,
    patch_new: Vec<Ladder>,
    patch_pairs: Vec<Pair>,
}

/// On the bench lines a patch costs about 1 k instructions per changed conductor, an
/// analysis from scratch about 12 k at 98 nodes and 100 k at 482: beyond
/// `8 + elements / PATCH_ELEMENTS_PER_CHANGE` changed conductors (a train that wrapped
/// round a bench line, a train that joined a chain) the analysis starts from scratch
/// (a change per 16 elements measured best against at most 16 or 64 changes).
const PATCH_ELEMENTS_PER_CHANGE: usize = 16;

/// The analysis of a [`StructuredLu`], borrowed field by field.
macro_rules! analysis {
    ($lu:expr) => {
        Analysis {
            items: &$lu.items,
            var: &$lu.var,
            piv: &$lu.piv,
            nbr_off: &$lu.nbr_off,
            nbr_slot: &$lu.nbr_slot,
            nbr_var: &$lu.nbr_var,
            asm_off: &$lu.asm_off,
            asm: &$lu.asm,
            cpl_off: &$lu.cpl_off,
            cpl: &$lu.cpl,
            ladders: &$lu.ladders,
            ladder_slots: &$lu.ladder_slots,
            pairs: &$lu.pairs,
            reference: $lu.key.reference,
        }
    };
}

/// The envelope of a [`StructuredLu`], borrowed field by field.
macro_rules! envelope {
    ($lu:expr) => {
        Envelope {
            row: &$lu.env_row,
            asm: &$lu.env_asm,
            lad: &$lu.env_lad,
            env: &mut $lu.env,
            lower: &mut $lu.env_l,
            b: &mut $lu.env_b,
        }
    };
}

impl StructuredLu {
    /// Analyses `topo` unless it equals the cached topology. Fails when an envelope row
    /// (symmetric matrices) or the front (others) would exceed [`CAP`] slots.
    pub fn analyse(&mut self, topo: &Topology) -> Result<(), NeedPivoting> {
        if !(self.analysed && self.key == *topo) {
            let mut key = std::mem::take(&mut self.key);
            let patched = if self.analysed {
                self.patch_ladders(&key, topo)
            } else {
                None
            };
            key.clone_from(topo);
            self.analysed = true;
            self.factored = false;
            self.analyses += 1;
            self.too_wide = self.analyse_uncached(&key, patched).is_err();
            self.key = key;
        }
        if self.too_wide {
            Err(NeedPivoting::TooWide)
        } else {
            Ok(())
        }
    }

    /// The analysis of `topo`; `patched` as [`Self::patch_ladders`] returned (the node
    /// incidences and the ladders already those of `topo` unless `None`).
    fn analyse_uncached(
        &mut self,
        topo: &Topology,
        patched: Option<bool>,
    ) -> Result<(), NeedPivoting> {
        if patched.is_none() {
            self.node_info(topo);
            self.find_ladders(topo);
        }
        // Junction level: the elements outside ladders, the ladders' end junctions and
        // the junctions, which determine it. Unchanged while trains only move within
        // (or between) occupied sections.
        let reuse = if patched == Some(true) {
            // Only the ladders' ends can differ from the last key (`patch_ladders`):
            // written over it in place.
            self.level_keys_patched += 1;
            let at = self.rkey_sep + 2 + 4 * topo.coupling.len();
            let ends = &mut self.rkey[at..at + 4 * self.ladders.len()];
            let mut same = true;
            for (k, l) in ends.chunks_exact_mut(4).zip(&self.ladders) {
                same &= *k == l.ends;
                k.copy_from_slice(&l.ends);
            }
            same
        } else {
            let mut rkey = std::mem::take(&mut self.rkey_scratch);
            rkey.clear();
            self.junction_level_key(topo, &mut rkey);
            let same = self.junction_level_ok.is_some() && rkey == self.rkey;
            std::mem::swap(&mut self.rkey, &mut rkey);
            self.rkey_scratch = rkey;
            same
        };
        self.junction_level_from_key(topo, reuse)
    }

    /// The key of the junction level (`rkey`) from the node incidences and the ladders.
    fn junction_level_key(&mut self, topo: &Topology, rkey: &mut Vec<u32>) {
        rkey.push(topo.node_count as u32);
        rkey.push(topo.reference as u32);
        let in_ladder = &self.visited[..];
        for (e, &[a, b]) in topo.two.iter().enumerate() {
            if a != b && !in_ladder[a as usize] && !in_ladder[b as usize] {
                rkey.extend([e as u32, a, b]);
            }
        }
        self.rkey_sep = rkey.len();
        rkey.push(NONE);
        for c in &topo.coupling {
            rkey.extend(c);
        }
        rkey.push(NONE);
        for l in &self.ladders {
            rkey.extend(l.ends);
        }
        // The junctions: a node on its own is in no element above.
        rkey.push(NONE);
        let r = topo.reference;
        rkey.extend(
            (0..topo.node_count as u32)
                .filter(|&x| x as usize != r && self.node[x as usize].junction),
        );
    }

    /// The rest of the analysis once the junction level's key is in `rkey` (`reuse`:
    /// the same as the last analysis's).
    fn junction_level_from_key(
        &mut self,
        topo: &Topology,
        reuse: bool,
    ) -> Result<(), NeedPivoting> {
        if !reuse {
            if topo.coupling.is_empty() {
                // Symmetric: the scalar steps run on the envelope, no front to simulate.
                let hash = key_hash(&self.rkey);
                let cached = self.cached_level(hash);
                if cached {
                    self.junction_levels_reused += 1;
                } else {
                    self.junction_order(topo);
                }
                self.clear_front();
                self.env_ok = cached || self.build_envelope(topo).is_some();
                self.junction_level_ok = Some(self.env_ok);
                if !cached && self.env_ok {
                    self.cache_level(hash);
                }
            } else {
                self.env_ok = false;
                self.env_row.clear();
                self.env_asm.clear();
                self.env_lad.clear();
                self.junction_level_ok = Some(self.junction_level(topo).is_ok());
            }
        }
        if self.junction_level_ok != Some(true) {
            return Err(NeedPivoting::TooWide);
        }
        let nf = self.nbr_slot.len();
        self.upper.resize(nf, 0.0);
        self.lower.resize(nf, 0.0);
        self.inv_piv.resize(self.var.len(), 0.0);
        self.pair_factors
            .resize(self.pairs.len(), PairFactor::default());
        self.pair_rhs.resize(self.pairs.len(), PairRhs::default());
        if self.env_ok {
            let len = self.env_row[self.var.len()] as usize + 1;
            reset(&mut self.env, len, 0.0);
            reset(&mut self.env_l, len, 0.0);
            reset(&mut self.env_b, self.var.len(), 0.0);
        }
        // The front is all zeros between factorisations (each pivot clears its row and
        // column, a failed factorisation clears everything).
        self.front.resize(STRIDE, [0.0; STRIDE]);
        Ok(())
    }

    /// Takes the junction level of key `self.rkey` from the cache (moving it to the
    /// most recent end); whether it was there.
    fn cached_level(&mut self, hash: u64) -> bool {
        let levels = &mut self.level_cache;
        let Some(i) = levels
            .iter()
            .position(|c| c.hash == hash && c.key == self.rkey)
        else {
            return false;
        };
        let c = levels.remove(i);
        self.items.clone_from(&c.items);
        self.var.clone_from(&c.var);
        self.env_row.clone_from(&c.env_row);
        self.env_asm.clone_from(&c.env_asm);
        self.env_lad.clone_from(&c.env_lad);
        levels.push(c);
        true
    }

    /// Keeps the junction level just analysed (key `self.rkey`), evicting the least
    /// recently used one when the cache is full (whose vectors it reuses).
    fn cache_level(&mut self, hash: u64) {
        let levels = &mut self.level_cache;
        let mut c = if levels.len() >= LEVEL_CACHE_ENTRIES {
            levels.remove(0)
        } else {
            CachedLevel::default()
        };
        c.hash = hash;
        c.key.clone_from(&self.rkey);
        c.items.clone_from(&self.items);
        c.var.clone_from(&self.var);
        c.env_row.clone_from(&self.env_row);
        c.env_asm.clone_from(&self.env_asm);
        c.env_lad.clone_from(&self.env_lad);
        levels.push(c);
    }

    /// Conductor and train incidences of every node, junctions.
    fn node_info(&mut self, topo: &Topology) {
        let n = topo.node_count;
        let r = topo.reference;
        reset(&mut self.node, n, NODE0);
        let node = &mut self.node[..];
        let two = &topo.two[..];
        let len = two.len();
        let nb = topo.branches.min(len);
        for (e, &[a, b]) in two[..nb].iter().enumerate() {
            if a != b {
                for x in [a, b] {
                    let d = &mut node[x as usize];
                    if d.bdeg < 2 {
                        d.be[d.bdeg as usize] = e as u32;
                    }
                    d.bdeg = d.bdeg.saturating_add(1);
                }
            }
        }
        // Non-branch elements: `[nb, lo)` and `[hi, len)` fixed, `[lo, hi)` free.
        let lo = topo.free.0.clamp(nb, len);
        let hi = topo.free.1.clamp(lo, len);
        for (e, &[a, b]) in two[lo..hi].iter().enumerate() {
            if a != b {
                for x in [a, b] {
                    let d = &mut node[x as usize];
                    if d.tdeg == 0 {
                        d.te = (lo + e) as u32;
                    }
                    d.tdeg = d.tdeg.saturating_add(1);
                }
            }
        }
        for &[a, b] in two[nb..lo].iter().chain(&two[hi..]) {
            node[a as usize].fixed = true;
            node[b as usize].fixed = true;
        }
        for &[ip, in_, op, on] in &topo.coupling {
            for x in [ip, in_, op, on] {
                node[x as usize].fixed = true;
            }
        }
        // A chain node without a train (the other conductor of a feeding or tie point)
        // is a junction too: the trains between two fixed points then form a ladder
        // whatever the points connect on either chain.
        for (i, d) in node.iter_mut().enumerate() {
            d.junction = d.is_junction(i == r);
            if d.bdeg > 2 {
                d.be = [NONE; 2];
            }
        }
    }

    /// Finds every ladder entered from a junction by a conductor (see [`Ladder`]) and
    /// marks its nodes (exactly those) `visited`.
    fn find_ladders(&mut self, topo: &Topology) {
        reset(&mut self.visited, topo.node_count, false);
        self.ladders.clear();
        self.pairs.clear();
        for e in 0..topo.branches {
            self.try_ladder_at(topo, e);
        }
        reset(&mut self.ladder_of, topo.node_count, NONE);
        self.set_ladder_of(0);
    }

    /// Records in `ladder_of` the entry of each ladder from `first` on at its nodes.
    fn set_ladder_of(&mut self, first: usize) {
        for l in &self.ladders[first..] {
            for p in &self.pairs[l.p0 as usize..(l.p0 + l.n) as usize] {
                for x in p.nodes {
                    self.ladder_of[x as usize] = l.entry;
                }
            }
        }
    }

    /// Brings the node incidences and the ladders of the last analysis (of `old`) to
    /// those [`Self::node_info`] and [`Self::find_ladders`] compute for `topo`, by
    /// redoing only the ladders near the conductors whose terminals changed (a train
    /// that passed a fixed point or another train: a few conductors of one chain).
    /// Returns `Some(true)` when the junction level's key can differ from the last one
    /// only in the ladders' ends (the same conductors, couplings and junctions outside
    /// the ladders, as many ladders), `Some(false)` when it must be built again, `None`
    /// when the patch does not apply (the caller then analyses from scratch; the state
    /// patched so far is all recomputed there).
    ///
    /// Exact, not approximate: `find_ladders` meets the conductors in order and starts
    /// a ladder at the first conductor from a junction into it (its `entry`); a ladder
    /// that succeeds from an entry depends only on the incidences of its own nodes
    /// (which no other ladder touches: its nodes' conductors lead to its own pairs or
    /// its end junctions), so the ladders away from the changes keep their pairs,
    /// orientation and entry, and the list is the ladders sorted by entry.
    fn patch_ladders(&mut self, old: &Topology, topo: &Topology) -> Option<bool> {
        let (n, nb, r) = (topo.node_count, topo.branches, topo.reference);
        let same_shape = old.node_count == n
            && old.reference == r
            && old.branches == nb
            && old.free == topo.free
            && old.two.len() == topo.two.len()
            && old.coupling == topo.coupling
            && nb <= topo.two.len()
            && self.node.len() == n;
        if !same_shape {
            return None;
        }
        // The conductors that changed (no other element may).
        self.changed.clear();
        let max_changes = 8 + topo.two.len() / PATCH_ELEMENTS_PER_CHANGE;
        const CHUNK: usize = 64;
        for (c, (oc, tc)) in old
            .two
            .chunks(CHUNK)
            .zip(topo.two.chunks(CHUNK))
            .enumerate()
        {
            if oc != tc {
                for (k, (o, t)) in oc.iter().zip(tc).enumerate() {
                    let e = c * CHUNK + k;
                    if o != t {
                        if e >= nb || self.changed.len() == max_changes {
                            return None;
                        }
                        self.changed.push(e as u32);
                    }
                }
            }
        }
        // Incidences: a conductor leaves the terminals it no longer has and joins the
        // new ones; each node's changes are applied together.
        self.incidence_changes.clear();
        let terminals = |[a, b]: [u32; 2]| if a != b { [a, b] } else { [NONE; 2] };
        for &e in &self.changed {
            let (was, is) = (
                terminals(old.two[e as usize]),
                terminals(topo.two[e as usize]),
            );
            for x in was.into_iter().filter(|&x| x != NONE && !is.contains(&x)) {
                self.incidence_changes.push((x, e, false));
            }
            for x in is.into_iter().filter(|&x| x != NONE && !was.contains(&x)) {
                self.incidence_changes.push((x, e, true));
            }
        }
        self.incidence_changes.sort_unstable();
        for group in self.incidence_changes.chunk_by(|p, q| p.0 == q.0) {
            change_conductors(&mut self.node[group[0].0 as usize], group)?;
        }
        // The region: every terminal of a changed conductor, old or new (a node whose
        // conductors are the same set may have a new neighbour).
        self.region.clear();
        for &e in &self.changed {
            self.region.extend(old.two[e as usize]);
            self.region.extend(topo.two[e as usize]);
        }
        let mut junctions_changed = false;
        for &x in &self.region {
            let d = &mut self.node[x as usize];
            let j = d.is_junction(x as usize == r);
            junctions_changed |= j != d.junction;
            d.junction = j;
        }
        // Region marks by generation: no clearing between patches.
        if self.region_gen.len() != n || self.patch_gen >= u32::MAX - 1 {
            self.region_gen.clear();
            self.region_gen.resize(n, 0);
            self.was_gen.clear();
            self.was_gen.resize(n, 0);
            self.patch_gen = 0;
        }
        self.patch_gen += 1;
        let patch_gen = self.patch_gen;
        for &x in &self.region {
            self.region_gen[x as usize] = patch_gen;
        }
        // The ladders that go: those with a node in the region and, when some node
        // stopped or started being a junction, those with an end in it. Their nodes
        // join the region.
        self.gone.clear();
        for &x in &self.region {
            let entry = self.ladder_of[x as usize];
            if entry != NONE {
                self.gone.push(entry);
            }
        }
        if junctions_changed {
            for l in &self.ladders {
                if l.ends
                    .iter()
                    .any(|&x| self.region_gen[x as usize] == patch_gen)
                {
                    self.gone.push(l.entry);
                }
            }
        }
        self.gone.sort_unstable();
        self.gone.dedup();
        let old_ladders = self.ladders.len();
        self.patch_ladders.clear();
        {
            let mut gone = self.gone.iter().peekable();
            for l in &self.ladders {
                if gone.peek() == Some(&&l.entry) {
                    gone.next();
                    for p in &self.pairs[l.p0 as usize..(l.p0 + l.n) as usize] {
                        for x in p.nodes {
                            self.visited[x as usize] = false;
                            self.ladder_of[x as usize] = NONE;
                            self.was_gen[x as usize] = patch_gen;
                            if self.region_gen[x as usize] != patch_gen {
                                self.region_gen[x as usize] = patch_gen;
                                self.region.push(x);
                            }
                        }
                    }
                } else {
                    self.patch_ladders.push(*l);
                }
            }
        }
        // Every interior node outside the kept ladders that a new ladder could hold: the
        // region closed over the conductors and trains between interior nodes.
        let other = |e: u32, x: usize| {
            let [a, b] = topo.two[e as usize];
            if a as usize == x { b } else { a }
        };
        let mut k = 0;
        while k < self.region.len() {
            let x = self.region[k] as usize;
            k += 1;
            let d = self.node[x];
            if d.junction {
                continue;
            }
            if d.tdeg > 1 {
                return None;
            }
            for y in [other(d.be[0], x), other(d.be[1], x), other(d.te, x)] {
                let y = y as usize;
                if self.region_gen[y] != patch_gen && !self.node[y].junction && !self.visited[y] {
                    self.region_gen[y] = patch_gen;
                    self.region.push(y as u32);
                }
            }
        }
        // The region's ladders, in the order `find_ladders` meets their entries.
        self.entries.clear();
        for &x in &self.region {
            let d = &self.node[x as usize];
            if !d.junction {
                for e in d.be {
                    if self.node[other(e, x as usize) as usize].junction {
                        self.entries.push(e);
                    }
                }
            }
        }
        self.entries.sort_unstable();
        self.entries.dedup();
        let first_new = self.ladders.len();
        let entries = std::mem::take(&mut self.entries);
        for &e in &entries {
            self.try_ladder_at(topo, e as usize);
        }
        self.entries = entries;
        self.set_ladder_of(first_new);
        // Kept and new ladders merged by entry, their pairs laid out in that order.
        self.patch_new.clear();
        self.patch_new.extend_from_slice(&self.ladders[first_new..]);
        self.ladders.clear();
        self.patch_pairs.clear();
        let (mut i, mut j) = (0, 0);
        while i < self.patch_ladders.len() || j < self.patch_new.len() {
            let take_kept = j == self.patch_new.len()
                || (i < self.patch_ladders.len()
                    && self.patch_ladders[i].entry < self.patch_new[j].entry);
            let mut l = if take_kept {
                i += 1;
                self.patch_ladders[i - 1]
            } else {
                j += 1;
                self.patch_new[j - 1]
            };
            let p0 = l.p0 as usize;
            l.p0 = self.patch_pairs.len() as u32;
            self.patch_pairs
                .extend_from_slice(&self.pairs[p0..p0 + l.n as usize]);
            self.ladders.push(l);
        }
        std::mem::swap(&mut self.pairs, &mut self.patch_pairs);
        // Whether the junction level's key may have changed beyond the ladders' ends.
        let (region_gen, was_gen) = (&self.region_gen, &self.was_gen);
        let visited = &self.visited;
        let was_in_ladder = |x: u32| {
            if region_gen[x as usize] == patch_gen {
                was_gen[x as usize] == patch_gen
            } else {
                visited[x as usize]
            }
        };
        let ladder_nodes_changed = self
            .region
            .iter()
            .any(|&x| was_in_ladder(x) != visited[x as usize]);
        let level_elements_changed = self.changed.iter().any(|&e| {
            let ([a, b], [c, d]) = (old.two[e as usize], topo.two[e as usize]);
            (a != b && !was_in_ladder(a) && !was_in_ladder(b))
                || (c != d && !visited[c as usize] && !visited[d as usize])
        });
        self.ladder_patches += 1;
        Some(
            !(junctions_changed
                || ladder_nodes_changed
                || level_elements_changed
                || self.ladders.len() != old_ladders),
        )
    }

    /// The step of [`Self::find_ladders`] at conductor `e`: a ladder entered by `e`
    /// from a junction to an interior node not yet in a ladder, if there is one.
    fn try_ladder_at(&mut self, topo: &Topology, e: usize) {
        let [a, b] = topo.two[e];
        let (ja, jb) = (
            self.node[a as usize].junction,
            self.node[b as usize].junction,
        );
        if ja != jb {
            let (j, w) = if ja { (a, b) } else { (b, a) };
            if !self.visited[w as usize] {
                self.ladder_from(topo, j as usize, w as usize, e as u32);
            }
        }
    }

    /// Recognises the ladder entered from junction `j` at interior node `w`; appends it
    /// (nodes marked visited) and returns true, or returns false with nothing changed.
    fn ladder_from(&mut self, topo: &Topology, j: usize, w: usize, entry: u32) -> bool {
        let other = |e: u32, x: u32| {
            let [a, b] = topo.two[e as usize];
            if a == x { b } else { a }
        };
        let boundary = |this: &Self, x: u32| this.node[x as usize].junction;
        // A rung: interior x with one train to an interior, unvisited partner.
        let partner = |this: &Self, x: u32| -> Option<u32> {
            let nx = &this.node[x as usize];
            if nx.tdeg != 1 {
                return None;
            }
            let y = other(nx.te, x);
            let ny = &this.node[y as usize];
            let ok = !ny.junction && !this.visited[y as usize] && ny.tdeg == 1;
            ok.then_some(y)
        };
        let (w32, j32) = (w as u32, j as u32);
        let Some(y) = partner(self, w32) else {
            return self.chain_from(topo, j, w, entry);
        };
        // Conductor entering the contact-side chain from j, the rail-side one from a
        // junction next to the partner.
        let [b0, b1] = self.node[w].be;
        let ex = match (other(b0, w32) == j32, other(b1, w32) == j32) {
            (true, false) => b0,
            (false, true) => b1,
            _ => return false,
        };
        let [c0, c1] = self.node[y as usize].be;
        let ey = if boundary(self, other(c0, y)) {
            c0
        } else if boundary(self, other(c1, y)) {
            c1
        } else {
            return false;
        };
        let p0 = self.pairs.len();
        let a_ends = [j32, other(ey, y)];
        let (mut x, mut y, mut ex, mut ey) = (w32, y, ex, ey);
        let next = |e: u32, be: &[u32; 2]| if be[0] == e { be[1] } else { be[0] };
        loop {
            self.pairs.push(Pair {
                nodes: [x, y],
                gc: ex,
                gr: ey,
                t: self.node[x as usize].te,
            });
            self.visited[x as usize] = true;
            self.visited[y as usize] = true;
            let (nex, ney) = (
                next(ex, &self.node[x as usize].be),
                next(ey, &self.node[y as usize].be),
            );
            let (nx, ny) = (other(nex, x), other(ney, y));
            match (boundary(self, nx), boundary(self, ny)) {
                (true, true) => {
                    self.ladders.push(Ladder {
                        p0: p0 as u32,
                        n: (self.pairs.len() - p0) as u32,
                        ends: [a_ends[0], a_ends[1], nx, ny],
                        close: [nex, ney],
                        entry,
                        chain: false,
                    });
                    return true;
                }
                // `partner` refuses visited nodes: no cycles.
                (false, false) if !self.visited[nx as usize] && partner(self, nx) == Some(ny) => {
                    (x, y, ex, ey) = (nx, ny, nex, ney);
                }
                _ => break,
            }
        }
        for p in &self.pairs[p0..] {
            for v in p.nodes {
                self.visited[v as usize] = false;
            }
        }
        self.pairs.truncate(p0);
        false
    }

    /// Recognises the chain entered from junction `j` at interior node `w` (see
    /// [`Ladder`]): interior nodes, each with one train, to the reference, walked along
    /// the conductors up to the next junction. Appends it (nodes marked visited) and
    /// returns true, or returns false with nothing changed. Like a ladder, a chain
    /// depends only on the incidences of its own nodes and whether its ends are
    /// junctions, which `patch_ladders` relies on.
    fn chain_from(&mut self, topo: &Topology, j: usize, w: usize, entry: u32) -> bool {
        let r = topo.reference as u32;
        let other = |e: u32, x: u32| {
            let [a, b] = topo.two[e as usize];
            if a == x { b } else { a }
        };
        let on_chain = |this: &Self, x: u32| {
            let nx = &this.node[x as usize];
            !nx.junction && !this.visited[x as usize] && nx.tdeg == 1 && other(nx.te, x) == r
        };
        let (w32, j32) = (w as u32, j as u32);
        if !on_chain(self, w32) {
            return false;
        }
        let [b0, b1] = self.node[w].be;
        let ex = match (other(b0, w32) == j32, other(b1, w32) == j32) {
            (true, false) => b0,
            (false, true) => b1,
            _ => return false,
        };
        let p0 = self.pairs.len();
        let (mut x, mut ex) = (w32, ex);
        loop {
            self.pairs.push(Pair {
                nodes: [x, x],
                gc: ex,
                gr: NONE,
                t: self.node[x as usize].te,
            });
            self.visited[x as usize] = true;
            let be = self.node[x as usize].be;
            let nex = if be[0] == ex { be[1] } else { be[0] };
            let nx = other(nex, x);
            if self.node[nx as usize].junction {
                self.ladders.push(Ladder {
                    p0: p0 as u32,
                    n: (self.pairs.len() - p0) as u32,
                    ends: [j32, r, nx, r],
                    close: [nex, NONE],
                    entry,
                    chain: true,
                });
                return true;
            }
            // `on_chain` refuses visited nodes: no cycles.
            if !on_chain(self, nx) {
                break;
            }
            (x, ex) = (nx, nex);
        }
        for p in &self.pairs[p0..] {
            self.visited[p.nodes[0] as usize] = false;
        }
        self.pairs.truncate(p0);
        false
    }

    /// Empties the front-path analysis (unused on the envelope).
    fn clear_front(&mut self) {
        self.piv.clear();
        self.nbr_off.clear();
        self.nbr_slot.clear();
        self.nbr_var.clear();
        self.asm_off.clear();
        self.asm.clear();
        self.cpl_off.clear();
        self.cpl.clear();
        self.ladder_slots.clear();
    }

    /// The junction-level elements (g index, a, b) of `rkey` into `elems`.
    fn elems_from_key(&mut self) {
        let sep = self.rkey_sep;
        self.elems.clear();
        self.elems.extend(
            self.rkey[2..sep]
                .chunks_exact(3)
                .map(|c| [c[0], c[1], c[2]]),
        );
    }

    /// Elimination order and front simulation of the junction level.
    fn junction_level(&mut self, topo: &Topology) -> Result<(), NeedPivoting> {
        self.junction_order(topo);
        let elems = std::mem::take(&mut self.elems);
        let result = self.front_simulation(topo, &elems);
        self.elems = elems;
        result
    }

    /// Elimination order of the junction level: the junctions, the interior nodes
    /// outside ladders and the ladders as items (their end junctions as a clique), from
    /// `rkey` (whose elements it puts in `elems`).
    fn junction_order(&mut self, topo: &Topology) {
        let n = topo.node_count;
        let r = topo.reference;
        let valid = |x: u32| x as usize != r;
        self.elems_from_key();
        let elems = std::mem::take(&mut self.elems);
        // Adjacency (CSR, duplicates allowed) of the junction level, and the ladders at
        // each node.
        reset(&mut self.ptr, n + 1, 0);
        reset(&mut self.lptr, n + 1, 0);
        let pairs_of = |e: &[u32; 3]| [(e[1], e[2])];
        let cpl_pairs = |c: &[u32; 4]| [(c[0], c[2]), (c[0], c[3]), (c[1], c[2]), (c[1], c[3])];
        {
            let ptr = &mut self.ptr;
            let mut count = |a: u32, b: u32| {
                if a != b && valid(a) && valid(b) {
                    ptr[a as usize + 1] += 1;
                    ptr[b as usize + 1] += 1;
                }
            };
            for e in &elems {
                for (a, b) in pairs_of(e) {
                    count(a, b);
                }
            }
            for c in &topo.coupling {
                for (a, b) in cpl_pairs(c) {
                    count(a, b);
                }
            }
            for l in &self.ladders {
                for &x in &l.ends {
                    self.lptr[x as usize + 1] += 1;
                }
            }
            let (mut sp, mut sl) = (0, 0);
            for (p, q) in ptr[1..=n].iter_mut().zip(&mut self.lptr[1..=n]) {
                sp += *p;
                *p = sp;
                sl += *q;
                *q = sl;
            }
        }
        reset(&mut self.adj, self.ptr[n] as usize, 0);
        reset(&mut self.ladj, self.lptr[n] as usize, 0);
        {
            let (ptr, adj) = (&mut self.ptr, &mut self.adj);
            let mut push = |a: u32, b: u32| {
                if a != b && valid(a) && valid(b) {
                    let pa = &mut ptr[a as usize];
                    adj[*pa as usize] = b;
                    *pa += 1;
                    let pb = &mut ptr[b as usize];
                    adj[*pb as usize] = a;
                    *pb += 1;
                }
            };
            for e in &elems {
                for (a, b) in pairs_of(e) {
                    push(a, b);
                }
            }
            for c in &topo.coupling {
                for (a, b) in cpl_pairs(c) {
                    push(a, b);
                }
            }
            for (l, lad) in self.ladders.iter().enumerate() {
                for &x in &lad.ends {
                    let p = &mut self.lptr[x as usize];
                    self.ladj[*p as usize] = l as u32;
                    *p += 1;
                }
            }
            ptr.copy_within(0..n, 1);
            self.lptr.copy_within(0..n, 1);
            ptr[0] = 0;
            self.lptr[0] = 0;
        }

        // Order: junctions breadth first; before a junction, its ladders and its groups
        // of other interior nodes. `visited` holds the ladder nodes (from
        // `find_ladders`), which no junction-level element nor ladder end touches.
        reset(&mut self.ladder_done, self.ladders.len(), false);
        self.items.clear();
        self.var.clear();
        self.jqueue.clear();
        reset(&mut self.pos, n, u32::MAX);
        if r < n {
            self.visited[r] = true;
        }
        for s in 0..n {
            if self.node[s].junction && !self.visited[s] {
                self.visited[s] = true;
                self.jqueue.push(s as u32);
                let mut head = self.jqueue.len() - 1;
                while head < self.jqueue.len() {
                    let j = self.jqueue[head] as usize;
                    head += 1;
                    for t in self.lptr[j]..self.lptr[j + 1] {
                        let l = self.ladj[t as usize] as usize;
                        if !self.ladder_done[l] {
                            self.emit_ladder(l);
                        }
                    }
                    for t in self.ptr[j]..self.ptr[j + 1] {
                        let w = self.adj[t as usize] as usize;
                        if self.visited[w] {
                            continue;
                        }
                        self.visited[w] = true;
                        if self.node[w].junction {
                            self.jqueue.push(w as u32);
                        } else {
                            self.group_from(w);
                        }
                    }
                    self.scalar(j);
                }
            }
        }
        for l in 0..self.ladders.len() {
            if !self.ladder_done[l] {
                self.emit_ladder(l);
            }
        }
        for s in 0..n {
            if !self.visited[s] {
                self.visited[s] = true;
                self.group_from(s);
            }
        }
        // Back to the ladder nodes, which the next analysis may patch (`patch_ladders`).
        for (v, &l) in self.visited.iter_mut().zip(&self.ladder_of) {
            *v = l != NONE;
        }
        self.elems = elems;
    }

    /// Lays the scalar steps of the analysed order out as an envelope (see `env_row`)
    /// and maps the junction-level stamps and the ladders' Schur complements into it.
    /// The envelope of the matrix is that of its factor (fill stays inside it), so it
    /// follows from the stamps: row k ends at the last column that a stamp of any row
    /// up to k reaches. `None` when a row is wider than [`CAP`] (the general LU is
    /// then the better solver) or a node of the junction level has no step.
    fn build_envelope(&mut self, topo: &Topology) -> Option<()> {
        let (n, r) = (topo.node_count, topo.reference);
        let steps = self.var.len();
        reset(&mut self.env_pos, n, NONE);
        for (k, &v) in self.var.iter().enumerate() {
            self.env_pos[v as usize] = k as u32;
        }
        let pos = &self.env_pos;
        // Last column of each row of the matrix, in `env_row[1..]` for now.
        let last = &mut self.env_row;
        last.clear();
        last.push(0);
        last.extend(0..steps as u32);
        let mut join = |a: u32, b: u32| -> Option<()> {
            if a as usize == r || b as usize == r || a == b {
                return Some(());
            }
            let (pa, pb) = (pos[a as usize], pos[b as usize]);
            if pa == NONE || pb == NONE {
                return None;
            }
            let (i, j) = (pa.min(pb), pa.max(pb));
            let l = &mut last[i as usize + 1];
            *l = (*l).max(j);
            Some(())
        };
        for &[_, a, b] in &self.elems {
            join(a, b)?;
        }
        for l in &self.ladders {
            for (a, b) in [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)] {
                join(l.ends[a], l.ends[b])?;
            }
        }
        // Running maximum, then row offsets.
        let mut reach = 0u32;
        let mut at = 0u32;
        for k in 0..steps {
            reach = reach.max(last[k + 1]);
            let width = reach - k as u32;
            if width as usize > CAP {
                return None;
            }
            at += width + 1;
            last[k + 1] = at;
        }
        self.envelope_stamps(topo)
    }

    /// Offsets in the envelope of the junction-level stamps and of the ladders' Schur
    /// complements; `None` when one falls outside.
    fn envelope_stamps(&mut self, topo: &Topology) -> Option<()> {
        let r = topo.reference;
        let steps = self.var.len();
        let trash = self.env_row[steps];
        let (row, pos) = (&self.env_row, &self.env_pos);
        // Step of a node; `Some(None)` for the reference, `None` when it has none.
        let step = |x: u32| -> Option<Option<usize>> {
            if x as usize == r {
                Some(None)
            } else {
                let p = pos[x as usize];
                (p != NONE).then_some(Some(p as usize))
            }
        };
        let diag = |p: Option<usize>| p.map_or(trash, |p| row[p]);
        let entry = |a: Option<usize>, b: Option<usize>| -> Option<u32> {
            match (a, b) {
                (Some(a), Some(b)) => {
                    let (i, j) = (a.min(b), a.max(b));
                    let at = row[i] + (j - i) as u32;
                    (at < row[i + 1]).then_some(at)
                }
                _ => Some(trash),
            }
        };
        self.env_asm.clear();
        for &[e, a, b] in &self.elems {
            if a == b {
                continue;
            }
            let (pa, pb) = (step(a)?, step(b)?);
            if pa.is_none() && pb.is_none() {
                continue;
            }
            self.env_asm.push([e, diag(pa), diag(pb), entry(pa, pb)?]);
        }
        self.env_lad.clear();
        for l in &self.ladders {
            let mut ends = [None; 4];
            for (p, &x) in ends.iter_mut().zip(&l.ends) {
                *p = step(x)?;
            }
            let mut el = EnvLadder {
                diag: ends.map(diag),
                off: [trash; 6],
                mul: [1.0; 6],
            };
            for (i, &(a, b)) in LADDER_PAIRS.iter().enumerate() {
                if ends[a].is_some() && ends[a] == ends[b] {
                    (el.off[i], el.mul[i]) = (diag(ends[a]), 2.0);
                } else {
                    el.off[i] = entry(ends[a], ends[b])?;
                }
            }
            self.env_lad.push(el);
        }
        Some(())
    }

    /// Appends ladder `l` as an item (once); its end junctions join the queue.
    fn emit_ladder(&mut self, l: usize) {
        if self.ladder_done[l] {
            return;
        }
        self.ladder_done[l] = true;
        self.items.push(LADDER | l as u32);
        for e in self.ladders[l].ends {
            if !self.visited[e as usize] {
                self.visited[e as usize] = true;
                self.jqueue.push(e);
            }
        }
    }

    /// Appends a scalar elimination step of node `v`.
    fn scalar(&mut self, v: usize) {
        self.pos[v] = self.items.len() as u32;
        self.items.push(self.var.len() as u32);
        self.var.push(v as u32);
    }

    /// Eliminates the group of interior nodes (outside ladders) containing `w`,
    /// already marked visited, node by node, breadth first from `w`; junctions met on
    /// the way join the junction queue.
    fn group_from(&mut self, w: usize) {
        let mut idx = self.var.len();
        self.scalar(w);
        while idx < self.var.len() {
            let u = self.var[idx] as usize;
            idx += 1;
            for t in self.ptr[u]..self.ptr[u + 1] {
                let x = self.adj[t as usize] as usize;
                if self.visited[x] {
                    continue;
                }
                self.visited[x] = true;
                if self.node[x].junction {
                    self.jqueue.push(x as u32);
                } else {
                    self.scalar(x);
                }
            }
        }
    }

    /// Buckets the junction-level elements by the step of their first eliminated
    /// terminal and simulates the front: slots, exact fill by bitmasks, assembly lists,
    /// the ladders' end slots.
    fn front_simulation(
        &mut self,
        topo: &Topology,
        elems: &[[u32; 3]],
    ) -> Result<(), NeedPivoting> {
        let r = topo.reference;
        let valid = |x: u32| x as usize != r;
        let pos = &self.pos;
        // Scalar step of the first eliminated terminal (pos holds item indices, which
        // increase with the scalar step index).
        let first = |ts: &[u32]| -> u32 {
            ts.iter()
                .filter(|&&x| valid(x))
                .map(|&x| pos[x as usize])
                .min()
                .unwrap_or(u32::MAX)
        };
        // Counting sort by item: bucket i is `bucket[bstart[i]..bstart[i + 1]]`.
        let mi = self.items.len();
        let bstart = &mut self.bstart;
        reset(bstart, mi + 2, 0);
        let efirst = &mut self.efirst;
        efirst.clear();
        efirst.extend(elems.iter().map(|e| first(&e[1..])));
        for &i in efirst.iter() {
            if i != u32::MAX {
                bstart[i as usize + 2] += 1;
            }
        }
        let mut acc = 0;
        for b in &mut bstart[1..] {
            acc += *b;
            *b = acc;
        }
        reset(&mut self.bucket, bstart[mi + 1] as usize, [0; 3]);
        for (&i, e) in efirst.iter().zip(elems) {
            if i != u32::MAX {
                let at = &mut bstart[i as usize + 1];
                self.bucket[*at as usize] = *e;
                *at += 1;
            }
        }
        bstart.truncate(mi + 1);
        let mut cpl_steps = std::mem::take(&mut self.cpl_steps);
        cpl_steps.clear();
        cpl_steps.extend(
            topo.coupling
                .iter()
                .enumerate()
                .map(|(c, ts)| (first(ts), c as u32))
                .filter(|&(i, _)| i != u32::MAX),
        );
        cpl_steps.sort_unstable();

        reset(&mut self.slot_of, topo.node_count, u8::MAX);
        self.piv.clear();
        self.nbr_off.clear();
        self.nbr_slot.clear();
        self.nbr_var.clear();
        // Fill entries so far: `nbr_slot` and `nbr_var` are kept at least `STRIDE`
        // entries longer, so that a pivot writes its neighbours into fixed-size slices,
        // and cut to `nf` at the end.
        let mut nf = 0usize;
        self.asm_off.clear();
        self.asm.clear();
        self.cpl_off.clear();
        self.cpl.clear();
        reset(&mut self.ladder_slots, self.ladders.len(), [TRASH; 4]);
        let mut front = Front {
            mask: [0; STRIDE],
            var_of_slot: [0; STRIDE],
            free: (1u64 << CAP) - 1,
        };
        let slot_of = &mut self.slot_of;
        let mut next_cpl = 0;
        let mut result = Ok(());
        'items: for i in 0..mi {
            let item = self.items[i];
            if item & LADDER != 0 {
                let l = (item & !LADDER) as usize;
                let mut s4 = [TRASH; 4];
                for (k, &x) in self.ladders[l].ends.iter().enumerate() {
                    let Some(s) = front.slot(x, r, slot_of) else {
                        result = Err(NeedPivoting::TooWide);
                        break 'items;
                    };
                    s4[k] = s;
                }
                for a in 0..4 {
                    for b in a + 1..4 {
                        front.connect(s4[a], s4[b]);
                    }
                }
                self.ladder_slots[l] = s4;
                continue;
            }
            let k = item as usize;
            self.asm_off.push(self.asm.len() as u32);
            self.cpl_off.push(self.cpl.len() as u32);
            for idx in self.bstart[i]..self.bstart[i + 1] {
                let [e, a, b] = self.bucket[idx as usize];
                let (Some(sa), Some(sb)) = (front.slot(a, r, slot_of), front.slot(b, r, slot_of))
                else {
                    result = Err(NeedPivoting::TooWide);
                    break 'items;
                };
                front.connect(sa, sb);
                self.asm.push(Asm2 { g: e, sa, sb });
            }
            while next_cpl < cpl_steps.len() && cpl_steps[next_cpl].0 as usize == i {
                let c = cpl_steps[next_cpl].1 as usize;
                next_cpl += 1;
                let mut s = [TRASH; 4];
                for (q, &x) in topo.coupling[c].iter().enumerate() {
                    let Some(sx) = front.slot(x, r, slot_of) else {
                        result = Err(NeedPivoting::TooWide);
                        break 'items;
                    };
                    s[q] = sx;
                }
                for (a, b) in [(s[0], s[2]), (s[0], s[3]), (s[1], s[2]), (s[1], s[3])] {
                    front.connect(a, b);
                }
                self.cpl.push(AsmC {
                    g: (topo.two.len() + c) as u32,
                    s,
                });
            }
            let v = self.var[k];
            let Some(p) = front.slot(v, r, slot_of) else {
                result = Err(NeedPivoting::TooWide);
                break 'items;
            };
            self.piv.push(p);
            self.nbr_off.push(nf as u32);
            if self.nbr_slot.len() < nf + STRIDE {
                let m = (nf + STRIDE).max(2 * self.nbr_slot.len());
                self.nbr_slot.resize(m, 0);
                self.nbr_var.resize(m, 0);
            }
            let ns: &mut [u8; STRIDE] = (&mut self.nbr_slot[nf..nf + STRIDE]).try_into().unwrap();
            let nv: &mut [u32; STRIDE] = (&mut self.nbr_var[nf..nf + STRIDE]).try_into().unwrap();
            let nb = front.mask[sl(p)] & !(1u64 << p);
            let keep = !(1u64 << p);
            let mut bits = nb;
            let mut c = 0;
            while bits != 0 {
                let s = bits.trailing_zeros() as usize & (STRIDE - 1);
                bits &= bits - 1;
                ns[c & (STRIDE - 1)] = s as u8;
                nv[c & (STRIDE - 1)] = front.var_of_slot[s];
                c += 1;
                front.mask[s] = (front.mask[s] | nb) & !(1u64 << s) & keep;
            }
            nf += c;
            front.mask[sl(p)] = 0;
            front.free |= 1u64 << p;
            slot_of[v as usize] = u8::MAX;
        }
        self.cpl_steps = cpl_steps;
        self.nbr_slot.truncate(nf);
        self.nbr_var.truncate(nf);
        result?;
        self.asm_off.push(self.asm.len() as u32);
        self.cpl_off.push(self.cpl.len() as u32);
        self.nbr_off.push(self.nbr_slot.len() as u32);
        Ok(())
    }

    /// Number of unknowns of the analysed system.
    pub fn unknowns(&self) -> usize {
        self.var.len() + self.ladder_unknowns()
    }

    /// Off-diagonal entries of the stored upper factor (a ladder pair stores two 2x2
    /// blocks: to its successor and to its first junctions; a chain node two entries).
    pub fn fill_entries(&self) -> usize {
        let scalar = if self.env_ok {
            self.env_row[self.var.len()] as usize - self.var.len()
        } else {
            self.nbr_slot.len()
        };
        let swept: usize = self
            .ladders
            .iter()
            .map(|l| l.n as usize * if l.chain { 2 } else { 8 })
            .sum();
        scalar + swept
    }

    /// Unknowns eliminated in ladder (and chain) sweeps.
    pub fn ladder_unknowns(&self) -> usize {
        self.ladders.iter().map(|l| l.n as usize * l.width()).sum()
    }

    /// Largest number of fill neighbours of one pivot (5 in a ladder: the partner, the
    /// next pair and the two first junctions; 2 in a chain: the next node and A).
    pub fn max_fill_degree(&self) -> usize {
        let widths = |off: &[u32], diag: u32| {
            off.windows(2)
                .map(|w| (w[1] - w[0] - diag) as usize)
                .max()
                .unwrap_or(0)
        };
        let scalar = if self.env_ok {
            widths(&self.env_row, 1)
        } else {
            widths(&self.nbr_off, 0)
        };
        let swept = self
            .ladders
            .iter()
            .map(|l| if l.chain { 2 } else { 5 })
            .max()
            .unwrap_or(0);
        scalar.max(swept)
    }

    /// Factors the analysed matrix with element conductances `g` (see [`Topology`])
    /// plus `leak` on every diagonal, and solves `J x = b` in place. `b` is indexed by
    /// node; the reference entry is left untouched. On error `b` is left partly
    /// transformed and the workspaces are reset for the next call.
    pub fn factor_solve(
        &mut self,
        g: &[f64],
        leak: f64,
        b: &mut [f64],
    ) -> Result<(), NeedPivoting> {
        self.factored = false;
        if self.too_wide || !self.analysed {
            return Err(NeedPivoting::TooWide);
        }
        let an = analysis!(self);
        let fa = Factors {
            upper: &mut self.upper,
            lower: &mut self.lower,
            inv_piv: &mut self.inv_piv,
            pf: &mut self.pair_factors,
            pr: &mut self.pair_rhs,
        };
        // Without converter couplings the matrix is symmetric (every other element stamps
        // symmetrically) and its scalar steps run on the envelope (zeroed by each
        // factorisation); otherwise on the front.
        let r = if self.env_ok {
            let ev = envelope!(self);
            factor_solve_env(&an, ev, g, leak, fa, b)
        } else {
            let t = TRASH as usize;
            for i in 0..STRIDE {
                self.front[t][i] = 0.0;
                self.front[i][t] = 0.0;
            }
            let r = factor_solve(&an, g, leak, &mut self.front, fa, b);
            if r.is_err() {
                self.front.fill([0.0; STRIDE]);
            }
            r
        };
        self.factored = r.is_ok();
        r
    }

    /// Solves `J x = b` in place with the factors of the last successful
    /// [`Self::factor_solve`] (same conventions: `b` indexed by node, its reference entry
    /// zero and left untouched). Fails with [`NeedPivoting::NotFactored`] when there is none for the
    /// current analysis (never factored, the last factorisation failed, or re-analysed).
    /// Used for the chord steps of the Newton iteration (solver.rs).
    pub fn solve_factored(&mut self, b: &mut [f64]) -> Result<(), NeedPivoting> {
        if !self.factored || self.too_wide || !self.analysed {
            return Err(NeedPivoting::NotFactored);
        }
        let an = analysis!(self);
        if self.env_ok {
            let ev = envelope!(self);
            solve_factored_env(
                &an,
                ev,
                &self.inv_piv,
                &self.pair_rhs,
                &mut self.pair_factors,
                b,
            );
            return Ok(());
        }
        for &item in an.items {
            if item & LADDER != 0 {
                let l = &an.ladders[(item & !LADDER) as usize];
                ladder_rhs_forward(
                    l,
                    an.pairs,
                    an.reference,
                    &self.pair_rhs,
                    &mut self.pair_factors,
                    b,
                );
            } else {
                let k = item as usize;
                let (n0, n1) = (an.nbr_off[k] as usize, an.nbr_off[k + 1] as usize);
                let y = b[an.var[k] as usize];
                for (l, &x) in self.lower[n0..n1].iter().zip(&an.nbr_var[n0..n1]) {
                    b[x as usize] -= l * y;
                }
            }
        }
        backward(&an, &self.upper, &self.inv_piv, &self.pair_factors, b);
        Ok(())
    }
}

/// The analysis, borrowed by the numeric kernels.
struct Analysis<'a> {
    items: &'a [u32],
    var: &'a [u32],
    piv: &'a [u8],
    nbr_off: &'a [u32],
    nbr_slot: &'a [u8],
    nbr_var: &'a [u32],
    asm_off: &'a [u32],
    asm: &'a [Asm2],
    cpl_off: &'a [u32],
    cpl: &'a [AsmC],
    ladders: &'a [Ladder],
    ladder_slots: &'a [[u8; 4]],
    pairs: &'a [Pair],
    reference: usize,
}

/// The numeric factors, written by the factorisation.
struct Factors<'a> {
    upper: &'a mut [f64],
    lower: &'a mut [f64],
    inv_piv: &'a mut [f64],
    pf: &'a mut [PairFactor],
    pr: &'a mut [PairRhs],
}

/// Numeric factorisation with forward substitution, then backward substitution (free
/// functions over slices, so that the compiler knows the front does not alias the
/// analysis). The front path: matrices with converter couplings (numerically
/// non-symmetric); symmetric ones run on the envelope ([`factor_solve_env`]).
fn factor_solve(
    an: &Analysis,
    g: &[f64],
    leak: f64,
    f: &mut [[f64; STRIDE]],
    fa: Factors,
    b: &mut [f64],
) -> Result<(), NeedPivoting> {
    let f: &mut Front64 = (&mut f[..STRIDE]).try_into().expect("front of STRIDE rows");
    for &item in an.items {
        if item & LADDER != 0 {
            let li = (item & !LADDER) as usize;
            let l = &an.ladders[li];
            let schur = ladder_forward(l, an.pairs, an.reference, g, leak, fa.pf, fa.pr, b)?;
            scatter_front(&schur, an.ladder_slots[li], f);
        } else {
            let k = item as usize;
            assemble(an, k, g, f);
            let (n0, n1) = (an.nbr_off[k] as usize, an.nbr_off[k + 1] as usize);
            let step = Step {
                p: sl(an.piv[k]),
                piv_var: an.var[k] as usize,
                slots: &an.nbr_slot[n0..n1],
                vars: &an.nbr_var[n0..n1],
            };
            let (lo, up) = (&mut fa.lower[n0..n1], &mut fa.upper[n0..n1]);
            fa.inv_piv[k] = match n1 - n0 {
                1 => eliminate::<1>(&step, leak, f, lo, up, b),
                2 => eliminate::<2>(&step, leak, f, lo, up, b),
                3 => eliminate::<3>(&step, leak, f, lo, up, b),
                4 => eliminate::<4>(&step, leak, f, lo, up, b),
                5 => eliminate::<5>(&step, leak, f, lo, up, b),
                6 => eliminate::<6>(&step, leak, f, lo, up, b),
                7 => eliminate::<7>(&step, leak, f, lo, up, b),
                8 => eliminate::<8>(&step, leak, f, lo, up, b),
                9 => eliminate::<9>(&step, leak, f, lo, up, b),
                10 => eliminate::<10>(&step, leak, f, lo, up, b),
                _ => eliminate_any(&step, leak, f, lo, up, b),
            }?;
        }
    }
    backward(an, fa.upper, fa.inv_piv, fa.pf, b);
    Ok(())
}

/// The envelope of a [`StructuredLu`], borrowed field by field.
struct Envelope<'a> {
    row: &'a [u32],
    asm: &'a [[u32; 4]],
    lad: &'a [EnvLadder],
    env: &'a mut [f64],
    lower: &'a mut [f64],
    b: &'a mut [f64],
}

/// [`factor_solve`] of a symmetric matrix on the envelope: the ladders first (each
/// leaves its Schur complement on its end junctions), then the junction-level stamps,
/// then the scalar steps in the analysed order as a variable-band LDL^T (right-looking:
/// a pivot updates the rows of its neighbours, each one contiguous slice), with the
/// forward substitution on the way; then both backward substitutions.
fn factor_solve_env(
    an: &Analysis,
    ev: Envelope,
    g: &[f64],
    leak: f64,
    fa: Factors,
    b: &mut [f64],
) -> Result<(), NeedPivoting> {
    let Envelope {
        row,
        asm,
        lad,
        env,
        lower,
        b: eb,
    } = ev;
    env.fill(0.0);
    for (l, el) in an.ladders.iter().zip(lad) {
        let s = ladder_forward(l, an.pairs, an.reference, g, leak, fa.pf, fa.pr, b)?;
        for ((&at, &m), &v) in el.off.iter().zip(&el.mul).zip(&s.off) {
            env[at as usize] += m * v;
        }
        for (&at, &v) in el.diag.iter().zip(&s.diag) {
            env[at as usize] += v;
        }
    }
    for &[e, oa, ob, oab] in asm {
        let gv = g[e as usize];
        env[oa as usize] += gv;
        env[ob as usize] += gv;
        env[oab as usize] -= gv;
    }
    let steps = an.var.len();
    for (y, &v) in eb.iter_mut().zip(an.var) {
        *y = b[v as usize];
    }
    // The next step's diagonal and right-hand side come from the step before in
    // registers (see `Carry`).
    let mut carry = Carry {
        diag: row.first().map_or(0.0, |&r| env[r as usize]),
        b: eb.first().copied().unwrap_or(0.0),
    };
    for k in 0..steps {
        let st = EnvStep {
            k,
            r0: row[k] as usize,
            r1: row[k + 1] as usize,
        };
        let c = &mut carry;
        fa.inv_piv[k] = match st.r1 - st.r0 - 1 {
            0 => env_eliminate::<0>(&st, row, leak, env, lower, eb, c),
            1 => env_eliminate::<1>(&st, row, leak, env, lower, eb, c),
            2 => env_eliminate::<2>(&st, row, leak, env, lower, eb, c),
            3 => env_eliminate::<3>(&st, row, leak, env, lower, eb, c),
            4 => env_eliminate::<4>(&st, row, leak, env, lower, eb, c),
            5 => env_eliminate::<5>(&st, row, leak, env, lower, eb, c),
            6 => env_eliminate::<6>(&st, row, leak, env, lower, eb, c),
            7 => env_eliminate::<7>(&st, row, leak, env, lower, eb, c),
            8 => env_eliminate::<8>(&st, row, leak, env, lower, eb, c),
            9 => env_eliminate::<9>(&st, row, leak, env, lower, eb, c),
            10 => env_eliminate::<10>(&st, row, leak, env, lower, eb, c),
            _ => env_eliminate_any(&st, (row, leak), (env, lower), eb, c),
        }?;
    }
    env_backward_all(an, row, lower, fa.inv_piv, eb, fa.pf, b);
    Ok(())
}

/// The backward substitutions after an envelope forward pass: the scalar steps (`eb`,
/// in step order), scattered into `b`, then every ladder from its solved ends.
fn env_backward_all(
    an: &Analysis,
    row: &[u32],
    lower: &[f64],
    inv_piv: &[f64],
    eb: &mut [f64],
    pf: &[PairFactor],
    b: &mut [f64],
) {
    env_backward(row, lower, inv_piv, eb);
    for (&y, &v) in eb.iter().zip(an.var) {
        b[v as usize] = y;
    }
    for l in an.ladders {
        ladder_backward(l, an.pairs, pf, b);
    }
}

/// Scalar step `k` of the envelope, its row `env[r0..r1]`.
struct EnvStep {
    k: usize,
    r0: usize,
    r1: usize,
}

/// The values an envelope step hands to the next in registers: the next pivot's
/// diagonal (without the leakage) and right-hand side, both after this step's update.
/// Through memory they would be stored and read back at once, on the serial chain of
/// the elimination (`results/bench/2026-12-15-perf11.md`).
struct Carry {
    diag: f64,
    b: f64,
}

/// Eliminates envelope step `st` with exactly `W` neighbours (unrolled): the pivot
/// test, the multipliers (stored in `lower`), the forward substitution of `b` and the
/// rank-one update of the `W` following rows (row `k + 1 + j` takes columns
/// `k + 1 + j ..= k + W`, the start of its slice). The step's diagonal and right-hand
/// side come from `carry`, which then holds the next step's. Returns the inverse pivot.
#[inline(always)]
fn env_eliminate<const W: usize>(
    st: &EnvStep,
    row: &[u32],
    leak: f64,
    env: &mut [f64],
    lower: &mut [f64],
    b: &mut [f64],
    carry: &mut Carry,
) -> Result<f64, NeedPivoting> {
    let &EnvStep { k, r0, r1 } = st;
    let (head, tail) = env.split_at_mut(r1);
    let piv = carry.diag + leak;
    // The row is loaded entry by entry (`black_box` as in `env_axpy`): the step before
    // has just updated it from its diagonal, one entry before `u` starts, in pairs, and
    // paired loads here would each straddle two of those stores.
    let u: &[f64; W] = &std::array::from_fn(|j| *std::hint::black_box(&head[r0 + 1 + j]));
    let usum = u.iter().fold(0.0, |s, x| s + x.abs());
    let inv = pivot_inverse(piv, usum, usum)?;
    let l: [f64; W] = std::array::from_fn(|j| u[j] * inv);
    let lo: &mut [f64; W] = (&mut lower[r0 + 1..r1]).try_into().unwrap();
    *lo = l;
    let (y, rest) = b[k..].split_first_mut().unwrap();
    *y = carry.b;
    let y = *y;
    if W == 0 {
        carry.diag = tail.first().copied().unwrap_or(0.0);
        carry.b = rest.first().copied().unwrap_or(0.0);
        return Ok(inv);
    }
    let bs: &mut [f64] = &mut rest[..W];
    for j in 1..W {
        bs[j] -= l[j] * y;
    }
    carry.b = bs[0] - l[0] * y;
    // Row `k + 1` starts the tail (`at[0] == r1`); its diagonal is the next pivot's.
    let d0 = &mut tail[..W];
    d0[0] -= l[0] * u[0];
    carry.diag = d0[0];
    for c in 1..W {
        d0[c] -= l[0] * u[c];
    }
    let at: &[u32; W] = row[k + 1..k + 1 + W].try_into().unwrap();
    for j in 1..W {
        let d = &mut tail[at[j] as usize - r1..][..W - j];
        for c in 0..W - j {
            d[c] -= l[j] * u[j + c];
        }
    }
    Ok(inv)
}

/// [`env_eliminate`] for any number of neighbours (`lu`: the envelope and the lower
/// factor).
fn env_eliminate_any(
    st: &EnvStep,
    (row, leak): (&[u32], f64),
    lu: (&mut [f64], &mut [f64]),
    b: &mut [f64],
    carry: &mut Carry,
) -> Result<f64, NeedPivoting> {
    let (head, tail) = lu.0.split_at_mut(st.r1);
    let u = &head[st.r0 + 1..];
    let usum = u.iter().fold(0.0, |s, x| s + x.abs());
    let inv = pivot_inverse(carry.diag + leak, usum, usum)?;
    let l = &mut lu.1[st.r0 + 1..st.r1];
    l.iter_mut().zip(u).for_each(|(l, u)| *l = u * inv);
    let (y, rest) = b[st.k..].split_first_mut().unwrap();
    *y = carry.b;
    rest.iter_mut().zip(&*l).for_each(|(x, l)| *x -= l * *y);
    for (j, (&at, &lj)) in row[st.k + 1..].iter().zip(&*l).enumerate() {
        let d = &mut tail[at as usize - st.r1..];
        d.iter_mut().zip(&u[j..]).for_each(|(d, u)| *d -= lj * u);
    }
    carry.diag = tail.first().copied().unwrap_or(0.0);
    carry.b = rest.first().copied().unwrap_or(0.0);
    Ok(inv)
}

/// `s - sum v[i] x[i]` for exactly `W` terms, `x[0]` last, with `x[0]` passed in a
/// register (`x0`) rather than read from `x`: it is the unknown solved just before, so
/// the other terms are summed while it is computed and only one product and
/// subtraction per step lie on the serial chain of the substitution (in order, each
/// step waited for the previous one's whole sum: the reference day's backward
/// substitutions took half as long again), and no store-to-load round trip through
/// memory either (`results/bench/2026-12-15-perf11.md`).
#[inline(always)]
fn env_dot_sub<const W: usize>(mut s: f64, v: &[f64], x: &[f64], x0: f64) -> f64 {
    let (v, x): (&[f64; W], &[f64; W]) = (v.try_into().unwrap(), x[..W].try_into().unwrap());
    for i in (1..W).rev() {
        s -= v[i] * x[i];
    }
    s - v[0] * x0
}

/// Backward substitution of the scalar steps on the envelope (`b` in step order) with
/// the lower factor: `x_k = b_k / d_k - sum_j l_kj x_j` (LDL^T: `l = u / d`), so that
/// the division is off the serial chain too.
fn env_backward(row: &[u32], lower: &[f64], inv_piv: &[f64], b: &mut [f64]) {
    // The unknown solved in the previous step (`x_{k+1}`); the last row has no
    // neighbours, so its initial value is never read.
    let mut next = 0.0;
    for k in (0..inv_piv.len()).rev() {
        let (r0, r1) = (row[k] as usize, row[k + 1] as usize);
        let l = &lower[r0 + 1..r1];
        let (s, x) = b[k..].split_first_mut().unwrap();
        let (y, x) = (*s * inv_piv[k], &*x);
        next = match l.len() {
            0 => y,
            1 => env_dot_sub::<1>(y, l, x, next),
            2 => env_dot_sub::<2>(y, l, x, next),
            3 => env_dot_sub::<3>(y, l, x, next),
            4 => env_dot_sub::<4>(y, l, x, next),
            5 => env_dot_sub::<5>(y, l, x, next),
            6 => env_dot_sub::<6>(y, l, x, next),
            7 => env_dot_sub::<7>(y, l, x, next),
            8 => env_dot_sub::<8>(y, l, x, next),
            _ => l.iter().zip(x).rev().fold(y, |s, (l, x)| s - l * x),
        };
        *s = next;
    }
}

/// [`StructuredLu::solve_factored`] on the envelope.
fn solve_factored_env(
    an: &Analysis,
    ev: Envelope,
    inv_piv: &[f64],
    pr: &[PairRhs],
    pf: &mut [PairFactor],
    b: &mut [f64],
) {
    let Envelope {
        row, lower, b: eb, ..
    } = ev;
    for l in an.ladders {
        ladder_rhs_forward(l, an.pairs, an.reference, pr, pf, b);
    }
    for (y, &v) in eb.iter_mut().zip(an.var) {
        *y = b[v as usize];
    }
    // Each step's value comes from the step before in a register (its last update),
    // not through a store and a reload (see `env_dot_sub`).
    let mut next = eb.first().copied().unwrap_or(0.0);
    for k in 0..inv_piv.len() {
        let (r0, r1) = (row[k] as usize, row[k + 1] as usize);
        let l = &lower[r0 + 1..r1];
        let (yk, x) = eb[k..].split_first_mut().unwrap();
        let y = next;
        *yk = y;
        next = match l.len() {
            0 => x.first().copied().unwrap_or(0.0),
            1 => env_axpy::<1>(y, l, x),
            2 => env_axpy::<2>(y, l, x),
            3 => env_axpy::<3>(y, l, x),
            4 => env_axpy::<4>(y, l, x),
            5 => env_axpy::<5>(y, l, x),
            6 => env_axpy::<6>(y, l, x),
            7 => env_axpy::<7>(y, l, x),
            8 => env_axpy::<8>(y, l, x),
            _ => {
                for (x, l) in x[1..].iter_mut().zip(&l[1..]) {
                    *x -= l * y;
                }
                x[0] - l[0] * y
            }
        };
    }
    env_backward_all(an, row, lower, inv_piv, eb, pf, b);
}

/// `x[i] -= l[i] y` for exactly `W` terms but the first, which is returned
/// (`x[0] - l[0] y`, the next step's value) instead of stored.
///
/// Each entry is read, updated and stored on its own: `black_box` (an identity, here a
/// barrier the compiler may not move memory accesses across) keeps the compiler from
/// pairing neighbouring entries into vector loads and stores. The next step's update
/// starts one entry further along, so its vector loads would straddle two of this
/// step's vector stores, which the processor's store-to-load forwarding cannot serve:
/// on the reference network's chord solves the pairs cost 3.5 % of the whole power-flow
/// step (`results/bench/2026-12-15-perf11.md`). The arithmetic is the same either way.
#[inline(always)]
fn env_axpy<const W: usize>(y: f64, l: &[f64], x: &mut [f64]) -> f64 {
    let (l, x): (&[f64; W], &mut [f64; W]) =
        (l.try_into().unwrap(), (&mut x[..W]).try_into().unwrap());
    for i in 1..W {
        x[i] -= l[i] * y;
        std::hint::black_box(&x[i]);
    }
    x[0] - l[0] * y
}

/// Backward substitution of the whole system, in reverse elimination order.
fn backward(an: &Analysis, upper: &[f64], inv_piv: &[f64], pf: &[PairFactor], b: &mut [f64]) {
    for &item in an.items.iter().rev() {
        if item & LADDER != 0 {
            let l = &an.ladders[(item & !LADDER) as usize];
            ladder_backward(l, an.pairs, pf, b);
        } else {
            let k = item as usize;
            let (n0, n1) = (an.nbr_off[k] as usize, an.nbr_off[k + 1] as usize);
            let (u, x) = (&upper[n0..n1], &an.nbr_var[n0..n1]);
            let s = b[an.var[k] as usize];
            let s = match n1 - n0 {
                0 => s,
                1 => dot_sub::<1>(s, u, x, b),
                2 => dot_sub::<2>(s, u, x, b),
                3 => dot_sub::<3>(s, u, x, b),
                4 => dot_sub::<4>(s, u, x, b),
                5 => dot_sub::<5>(s, u, x, b),
                6 => dot_sub::<6>(s, u, x, b),
                7 => dot_sub::<7>(s, u, x, b),
                8 => dot_sub::<8>(s, u, x, b),
                _ => u.iter().zip(x).fold(s, |s, (u, &x)| s - u * b[x as usize]),
            };
            b[an.var[k] as usize] = s * inv_piv[k];
        }
    }
}

/// `s - sum u[i] b[x[i]]` (in order) for exactly `D` terms.
#[inline(always)]
fn dot_sub<const D: usize>(mut s: f64, u: &[f64], x: &[u32], b: &[f64]) -> f64 {
    let (u, x): (&[f64; D], &[u32; D]) = (u.try_into().unwrap(), x.try_into().unwrap());
    for i in 0..D {
        s -= u[i] * b[x[i] as usize];
    }
    s
}

/// Assembles the elements of scalar step `k` into the front (an element's two
/// terminals never share a slot).
#[inline(always)]
fn assemble(an: &Analysis, k: usize, g: &[f64], f: &mut Front64) {
    for a in &an.asm[an.asm_off[k] as usize..an.asm_off[k + 1] as usize] {
        let gv = g[a.g as usize];
        let (sa, sb) = (sl(a.sa), sl(a.sb));
        f[sa][sa] += gv;
        f[sb][sb] += gv;
        f[sa][sb] -= gv;
        f[sb][sa] -= gv;
    }
    for c in &an.cpl[an.cpl_off[k] as usize..an.cpl_off[k + 1] as usize] {
        let gv = g[c.g as usize];
        let [ip, in_, op, on] = c.s.map(sl);
        f[ip][op] += gv;
        f[ip][on] -= gv;
        f[in_][op] -= gv;
        f[in_][on] += gv;
    }
}

/// A scalar pivot: its front slot, its node, the slots and nodes of its fill neighbours.
struct Step<'a> {
    p: usize,
    piv_var: usize,
    slots: &'a [u8],
    vars: &'a [u32],
}

/// Eliminates the pivot of `st` with exactly `D` fill neighbours (unrolled): takes its
/// row (`up`) and column scaled by the inverse pivot (`lo`) out of the front, applies
/// the forward substitution to `b` and the rank-one Schur update to the front. Returns
/// the inverse pivot.
#[inline(always)]
fn eliminate<const D: usize>(
    st: &Step,
    leak: f64,
    f: &mut Front64,
    lo: &mut [f64],
    up: &mut [f64],
    b: &mut [f64],
) -> Result<f64, NeedPivoting> {
    let slots: &[u8; D] = st.slots.try_into().unwrap();
    let vars: &[u32; D] = st.vars.try_into().unwrap();
    let (lo, up): (&mut [f64; D], &mut [f64; D]) = (lo.try_into().unwrap(), up.try_into().unwrap());
    let s: [usize; D] = std::array::from_fn(|i| sl(slots[i]));
    let p = st.p;
    let piv = f[p][p] + leak;
    f[p][p] = 0.0;
    let (mut l, mut u) = ([0.0f64; D], [0.0f64; D]);
    let (mut lsum, mut usum) = (0.0f64, 0.0f64);
    for i in 0..D {
        l[i] = f[s[i]][p];
        u[i] = f[p][s[i]];
        f[s[i]][p] = 0.0;
        f[p][s[i]] = 0.0;
        lsum += l[i].abs();
        usum += u[i].abs();
    }
    let inv = pivot_inverse(piv, lsum, usum)?;
    let y = b[st.piv_var];
    *up = u;
    for i in 0..D {
        l[i] *= inv;
        b[vars[i] as usize] -= l[i] * y;
    }
    *lo = l;
    for j in 0..D {
        let row = &mut f[s[j]];
        for i in 0..D {
            row[s[i]] -= l[j] * u[i];
        }
    }
    Ok(inv)
}

/// [`eliminate`] for any number of fill neighbours.
fn eliminate_any(
    st: &Step,
    leak: f64,
    f: &mut Front64,
    lo: &mut [f64],
    up: &mut [f64],
    b: &mut [f64],
) -> Result<f64, NeedPivoting> {
    let p = st.p;
    let piv = f[p][p] + leak;
    f[p][p] = 0.0;
    let (mut lsum, mut usum) = (0.0f64, 0.0f64);
    for ((&s, lc), ur) in st.slots.iter().zip(lo.iter_mut()).zip(up.iter_mut()) {
        let s = sl(s);
        *lc = f[s][p];
        *ur = f[p][s];
        f[s][p] = 0.0;
        f[p][s] = 0.0;
        lsum += lc.abs();
        usum += ur.abs();
    }
    let inv = pivot_inverse(piv, lsum, usum)?;
    let y = b[st.piv_var];
    for (l, &x) in lo.iter_mut().zip(st.vars) {
        *l *= inv;
        b[x as usize] -= *l * y;
    }
    for (&sj, &l) in st.slots.iter().zip(lo.iter()) {
        let row = &mut f[sl(sj)];
        for (&si, &u) in st.slots.iter().zip(up.iter()) {
            row[sl(si)] -= l * u;
        }
    }
    Ok(inv)
}

/// The inverse of a scalar pivot that passes the threshold test against the sums of
/// the magnitudes of its column and row (stricter than against their largest entries;
/// written so that NaN fails).
#[inline(always)]
fn pivot_inverse(piv: f64, lsum: f64, usum: f64) -> Result<f64, NeedPivoting> {
    if !(piv.abs() > PIVOT_THRESHOLD * lsum.max(usum) && piv.abs() <= f64::MAX) {
        return Err(NeedPivoting::SmallPivot);
    }
    Ok(1.0 / piv)
}

/// Eliminates a ladder by a sweep from its A end: each pair's 2x2 block (contact,
/// rail) is inverted, its coupling to the A junctions (`S`, a 2x2 block after fill)
/// is carried to the next pair, and the A block, the A-B coupling and the B block
/// receive the Schur complement; the right-hand side is transformed on the way.
/// Pair k: `z_k = v_k - W_k z_A + H_k z_{k+1}`, with `W = M^-1 S`, `H = M^-1 G` (G the
/// diagonal of the conductors to the next pair) and `v = M^-1 b`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn ladder_forward(
    l: &Ladder,
    pairs: &[Pair],
    reference: usize,
    g: &[f64],
    leak: f64,
    pf: &mut [PairFactor],
    pr: &mut [PairRhs],
    b: &mut [f64],
) -> Result<LadderSchur, NeedPivoting> {
    if l.chain {
        return chain_forward(l, pairs, reference, g, leak, pf, pr, b);
    }
    let p0 = l.p0 as usize;
    let n = l.n as usize;
    let pairs = &pairs[p0..p0 + n];
    let pf = &mut pf[p0..p0 + n];
    let pr = &mut pr[p0..p0 + n];
    // Conductors into pair 0 from A.
    let (mut gc, mut gr) = (g[pairs[0].gc as usize], g[pairs[0].gr as usize]);
    // A block (symmetric: q11, q12, q22) starts with the conductors' own stamps.
    let (mut q11, mut q12, mut q22): (f64, f64, f64) = (gc, 0.0, gr);
    let (mut qa1, mut qa2) = (0.0, 0.0);
    // Coupling of the current pair to A (rows contact, rail; columns A_c, A_r).
    let (mut s11, mut s12, mut s21, mut s22): (f64, f64, f64, f64) = (-gc, 0.0, 0.0, -gr);
    // Fill into the current pair's block from the previous pair, and its rhs increment.
    let (mut f11, mut f12, mut f22): (f64, f64, f64) = (0.0, 0.0, 0.0);
    let (mut bi1, mut bi2) = (0.0, 0.0);
    let mut ok = true;
    for k in 0..n {
        let pk = &pairs[k];
        let t = g[pk.t as usize];
        let (ngc, ngr) = if k + 1 < n {
            (g[pairs[k + 1].gc as usize], g[pairs[k + 1].gr as usize])
        } else {
            (g[l.close[0] as usize], g[l.close[1] as usize])
        };
        let m11 = gc + ngc + t + leak - f11;
        let m12 = -t - f12;
        let m22 = gr + ngr + t + leak - f22;
        // Two scalar pivots, m11 and det / m11, each against the sum of the magnitudes
        // of its row (a stricter test than against the largest entry).
        let det = m11 * m22 - m12 * m12;
        let row1 = m12.abs() + s11.abs() + s12.abs() + ngc.abs();
        let row2 = m12.abs() + s21.abs() + s22.abs() + ngr.abs();
        ok &= m11.abs() > PIVOT_THRESHOLD * row1 && det.abs() > PIVOT_THRESHOLD * row2 * m11.abs();
        let id = 1.0 / det;
        let (i11, i12, i22) = (m22 * id, -m12 * id, m11 * id);
        // W = M^-1 S.
        let w = [
            i11 * s11 + i12 * s21,
            i11 * s12 + i12 * s22,
            i12 * s11 + i22 * s21,
            i12 * s12 + i22 * s22,
        ];
        // Pair nodes are interior: never the reference.
        let (b1, b2) = (b[pk.nodes[0] as usize] + bi1, b[pk.nodes[1] as usize] + bi2);
        let v = [i11 * b1 + i12 * b2, i12 * b1 + i22 * b2];
        // A block and rhs: Q -= S^T W, qa -= S^T v.
        q11 -= s11 * w[0] + s21 * w[2];
        q12 -= s11 * w[1] + s21 * w[3];
        q22 -= s12 * w[1] + s22 * w[3];
        qa1 -= s11 * v[0] + s21 * v[1];
        qa2 -= s12 * v[0] + s22 * v[1];
        let h = [i11 * ngc, i12 * ngr, i12 * ngc, i22 * ngr];
        pf[k] = PairFactor { v, w, h };
        pr[k] = PairRhs {
            mi: [i11, i12, i22],
            s: [s11, s12, s21, s22],
            gn: [ngc, ngr],
        };
        // Next pair (or B): S' = G W, fill G M^-1 G, rhs G v.
        (s11, s12, s21, s22) = (ngc * w[0], ngc * w[1], ngr * w[2], ngr * w[3]);
        (f11, f12, f22) = (ngc * h[0], ngc * h[1], ngr * h[3]);
        (bi1, bi2) = (ngc * v[0], ngr * v[1]);
        (gc, gr) = (ngc, ngr);
    }
    if !(ok && q11.is_finite() && q22.is_finite() && s11.is_finite() && s22.is_finite()) {
        return Err(NeedPivoting::SmallPivot);
    }
    let mut add = |x: u32, v: f64| {
        if x as usize != reference {
            b[x as usize] += v;
        }
    };
    add(l.ends[0], qa1);
    add(l.ends[1], qa2);
    add(l.ends[2], bi1);
    add(l.ends[3], bi2);
    // Eliminating the last pair leaves (P - G H) z_B + G W z_A = b_B + G v on the B rows
    // (P: the closing conductors' own stamps), and the transpose coupling on the A rows.
    Ok(LadderSchur {
        diag: [q11, q22, gc - f11, gr - f22],
        off: [q12, s11, s12, s21, s22, -f12],
    })
}

/// [`ladder_forward`] of a chain (see [`Ladder`]): the same sweep with 1x1 blocks, a
/// tridiagonal (Thomas) elimination whose coupling to A is carried along. Node k:
/// `z_k = v_k - w_k z_A + h_k z_{k+1}`, with `w = s / m`, `h = g_next / m`, `v = b / m`
/// (`m` the pivot after the fill from node k - 1, `s` its coupling to A). It leaves
/// the Schur complement on (A, B) in the contact-side slots of [`LadderSchur`].
#[allow(clippy::too_many_arguments)]
#[cold]
#[inline(never)]
fn chain_forward(
    l: &Ladder,
    pairs: &[Pair],
    reference: usize,
    g: &[f64],
    leak: f64,
    pf: &mut [PairFactor],
    pr: &mut [PairRhs],
    b: &mut [f64],
) -> Result<LadderSchur, NeedPivoting> {
    let p0 = l.p0 as usize;
    let n = l.n as usize;
    let pairs = &pairs[p0..p0 + n];
    let pf = &mut pf[p0..p0 + n];
    let pr = &mut pr[p0..p0 + n];
    // Conductor into node 0 from A; the A diagonal starts with its own stamp.
    let mut gc = g[pairs[0].gc as usize];
    let (mut q, mut qa) = (gc, 0.0);
    // Coupling of the current node to A, fill into its diagonal, its rhs increment.
    let (mut s, mut f, mut bi) = (-gc, 0.0, 0.0);
    let mut ok = true;
    for (k, pk) in pairs.iter().enumerate() {
        let t = g[pk.t as usize];
        let ngc = match pairs.get(k + 1) {
            Some(next) => g[next.gc as usize],
            None => g[l.close[0] as usize],
        };
        let m = gc + ngc + t + leak - f;
        // Against the sum of the magnitudes of its row, as in `ladder_forward`.
        ok &= m.abs() > PIVOT_THRESHOLD * (s.abs() + ngc.abs());
        let im = 1.0 / m;
        // Chain nodes are interior: never the reference.
        let v = im * (b[pk.nodes[0] as usize] + bi);
        let (w, h) = (im * s, im * ngc);
        q -= s * w;
        qa -= s * v;
        pf[k] = PairFactor {
            v: [v, 0.0],
            w: [w, 0.0, 0.0, 0.0],
            h: [h, 0.0, 0.0, 0.0],
        };
        pr[k] = PairRhs {
            mi: [im, 0.0, 0.0],
            s: [s, 0.0, 0.0, 0.0],
            gn: [ngc, 0.0],
        };
        (s, f, bi, gc) = (ngc * w, ngc * h, ngc * v, ngc);
    }
    if !(ok && q.is_finite() && s.is_finite() && f.is_finite()) {
        return Err(NeedPivoting::SmallPivot);
    }
    for (x, v) in [(l.ends[0], qa), (l.ends[2], bi)] {
        if x as usize != reference {
            b[x as usize] += v;
        }
    }
    // The rail-side entries land on the reference and are dropped.
    Ok(LadderSchur {
        diag: [q, 0.0, gc - f, 0.0],
        off: [0.0, s, 0.0, 0.0, 0.0, 0.0],
    })
}

/// The Schur complement a ladder leaves on its end junctions (A contact, A rail,
/// B contact, B rail): `diag` on the four diagonals, `off[i]` on the symmetric pair of
/// entries [`LADDER_PAIRS`]`[i]` (A block, A-B coupling: S^T of the last pair over G,
/// B block: the closing conductors' own stamps minus the fill).
#[derive(Debug, Clone, Copy)]
struct LadderSchur {
    diag: [f64; 4],
    off: [f64; 6],
}

/// The end pairs (indices into `Ladder::ends`) of [`LadderSchur::off`].
const LADDER_PAIRS: [(usize, usize); 6] = [(0, 1), (2, 0), (2, 1), (3, 0), (3, 1), (2, 3)];

/// Where a ladder's Schur complement goes in the envelope: offsets of the four end
/// diagonals and of the six pairs of [`LadderSchur::off`], each pair with its
/// multiplier (2 when both ends are one node: both entries land on its diagonal).
#[derive(Debug, Clone, Copy)]
struct EnvLadder {
    diag: [u32; 4],
    off: [u32; 6],
    mul: [f64; 6],
}

/// Adds a ladder's Schur complement to the front at the slots of its ends. Each
/// off-diagonal value goes to (x, y) and (y, x) (both on the diagonal when two ends
/// share a slot).
#[inline]
fn scatter_front(s: &LadderSchur, slots: [u8; 4], f: &mut Front64) {
    let sl4 = slots.map(sl);
    for (&(a, b), &v) in LADDER_PAIRS.iter().zip(&s.off) {
        let (x, y) = (sl4[a], sl4[b]);
        f[x][y] += v;
        f[y][x] += v;
    }
    for (&x, &v) in sl4.iter().zip(&s.diag) {
        f[x][x] += v;
    }
}

/// Forward substitution of a ladder with its stored factors (the right-hand-side part
/// of [`ladder_forward`]): each pair's `v`, and the increments of its end junctions.
fn ladder_rhs_forward(
    l: &Ladder,
    pairs: &[Pair],
    reference: usize,
    pr: &[PairRhs],
    pf: &mut [PairFactor],
    b: &mut [f64],
) {
    let p0 = l.p0 as usize;
    let n = l.n as usize;
    let (pairs, pr, pf) = (&pairs[p0..p0 + n], &pr[p0..p0 + n], &mut pf[p0..p0 + n]);
    if l.chain {
        return chain_rhs_forward(l, pairs, reference, pr, pf, b);
    }
    let (mut qa1, mut qa2, mut bi1, mut bi2) = (0.0, 0.0, 0.0, 0.0);
    for ((pk, q), fk) in pairs.iter().zip(pr).zip(pf) {
        let [i11, i12, i22] = q.mi;
        let [s11, s12, s21, s22] = q.s;
        let (b1, b2) = (b[pk.nodes[0] as usize] + bi1, b[pk.nodes[1] as usize] + bi2);
        let v = [i11 * b1 + i12 * b2, i12 * b1 + i22 * b2];
        qa1 -= s11 * v[0] + s21 * v[1];
        qa2 -= s12 * v[0] + s22 * v[1];
        fk.v = v;
        (bi1, bi2) = (q.gn[0] * v[0], q.gn[1] * v[1]);
    }
    let mut add = |x: u32, v: f64| {
        if x as usize != reference {
            b[x as usize] += v;
        }
    };
    add(l.ends[0], qa1);
    add(l.ends[1], qa2);
    add(l.ends[2], bi1);
    add(l.ends[3], bi2);
}

/// [`ladder_rhs_forward`] of a chain (see [`chain_forward`]). Cold and out of line, as
/// [`chain_forward`] and [`chain_backward`]: the ladders' sweeps keep their code.
#[cold]
#[inline(never)]
fn chain_rhs_forward(
    l: &Ladder,
    pairs: &[Pair],
    reference: usize,
    pr: &[PairRhs],
    pf: &mut [PairFactor],
    b: &mut [f64],
) {
    let (mut qa, mut bi) = (0.0, 0.0);
    for ((pk, q), fk) in pairs.iter().zip(pr).zip(pf) {
        let v = q.mi[0] * (b[pk.nodes[0] as usize] + bi);
        qa -= q.s[0] * v;
        fk.v[0] = v;
        bi = q.gn[0] * v;
    }
    for (x, v) in [(l.ends[0], qa), (l.ends[2], bi)] {
        if x as usize != reference {
            b[x as usize] += v;
        }
    }
}

/// Back substitution of a chain (see [`chain_forward`]), from the B end.
#[cold]
#[inline(never)]
fn chain_backward(l: &Ladder, pairs: &[Pair], pf: &[PairFactor], b: &mut [f64]) {
    let (p0, n) = (l.p0 as usize, l.n as usize);
    // The reference entry of b is 0.
    let (ac, mut z) = (b[l.ends[0] as usize], b[l.ends[2] as usize]);
    for (q, p) in pf[p0..p0 + n].iter().zip(&pairs[p0..p0 + n]).rev() {
        z = q.v[0] - q.w[0] * ac + q.h[0] * z;
        b[p.nodes[0] as usize] = z;
    }
}

/// Back substitution of a ladder, from the B end, once its end junctions are solved.
#[inline]
fn ladder_backward(l: &Ladder, pairs: &[Pair], pf: &[PairFactor], b: &mut [f64]) {
    let p0 = l.p0 as usize;
    let n = l.n as usize;
    if l.chain {
        return chain_backward(l, pairs, pf, b);
    }
    // The reference entry of b is 0.
    let [ac, ar, bc, br] = l.ends.map(|x| b[x as usize]);
    let (mut z1, mut z2) = (bc, br);
    for k in (0..n).rev() {
        let q = &pf[p0 + k];
        let y1 = q.v[0] - q.w[0] * ac - q.w[1] * ar + q.h[0] * z1 + q.h[1] * z2;
        let y2 = q.v[1] - q.w[2] * ac - q.w[3] * ar + q.h[2] * z1 + q.h[3] * z2;
        let [c, r] = pairs[p0 + k].nodes;
        b[c as usize] = y1;
        b[r as usize] = y2;
        (z1, z2) = (y1, y2);
    }
}

/// Applies one node's conductor changes `(node, conductor, added)` to its incidences,
/// as [`StructuredLu::node_info`] would find them; `None` when that is not known (a
/// node left with at most two conductors of more, whose `be` was not kept) or the
/// changes do not fit the incidences.
fn change_conductors(d: &mut NodeInfo, changes: &[(u32, u32, bool)]) -> Option<()> {
    let added = changes.iter().filter(|c| c.2).count();
    let removed = changes.len() - added;
    if d.bdeg == u8::MAX || usize::from(d.bdeg) < removed {
        return None;
    }
    let deg = usize::from(d.bdeg) - removed + added;
    if deg >= usize::from(u8::MAX) {
        return None;
    }
    if deg > 2 {
        d.be = [NONE; 2];
    } else {
        if d.bdeg > 2 {
            return None;
        }
        let mut set = [NONE; 4];
        let mut len = 0;
        for &e in d.be.iter().filter(|&&e| e != NONE) {
            if !changes.iter().any(|c| c.1 == e && !c.2) {
                set[len] = e;
                len += 1;
            }
        }
        if len + removed != usize::from(d.bdeg) {
            return None;
        }
        for c in changes.iter().filter(|c| c.2) {
            set[len] = c.1;
            len += 1;
        }
        let set = &mut set[..len];
        set.sort_unstable();
        d.be = [NONE; 2];
        d.be[..len].copy_from_slice(set);
    }
    d.bdeg = deg as u8;
    Some(())
}

/// Conductor and train incidences of a node (analysis scratch).
#[derive(Debug, Clone, Copy, PartialEq)]
struct NodeInfo {
    /// The conductors at a node with at most two, in element order ([`NONE`] for the
    /// missing; both [`NONE`] at a node with more, a junction, where no ladder walk
    /// reads them).
    be: [u32; 2],
    /// The first train at the node.
    te: u32,
    /// Conductors at the node (saturating).
    bdeg: u8,
    /// Trains at the node (saturating).
    tdeg: u8,
    /// A terminal of a fixed element (not a conductor or a train) or of a coupling.
    fixed: bool,
    junction: bool,
}

impl NodeInfo {
    /// The junction rule of [`StructuredLu::node_info`].
    fn is_junction(&self, is_reference: bool) -> bool {
        self.fixed || self.bdeg != 2 || is_reference || self.tdeg == 0
    }
}

const NODE0: NodeInfo = NodeInfo {
    be: [NONE; 2],
    te: NONE,
    bdeg: 0,
    tdeg: 0,
    fixed: false,
    junction: false,
};

/// Front state of the analysis: fill masks over the slots, the variable in each slot,
/// free slots.
struct Front {
    /// Indexed by slot (masked: slot [`TRASH`] is never connected nor read).
    mask: [u64; STRIDE],
    var_of_slot: [u32; STRIDE],
    free: u64,
}

impl Front {
    /// Slot of node `x` (allocated on first use); [`TRASH`] for the reference; `None`
    /// when the front is full.
    fn slot(&mut self, x: u32, reference: usize, slot_of: &mut [u8]) -> Option<u8> {
        if x as usize == reference {
            return Some(TRASH);
        }
        let s = slot_of[x as usize];
        if s != u8::MAX {
            return Some(s);
        }
        if self.free == 0 {
            return None;
        }
        let s = self.free.trailing_zeros() as u8;
        self.free &= !(1u64 << s);
        self.mask[sl(s)] = 0;
        self.var_of_slot[sl(s)] = x;
        slot_of[x as usize] = s;
        Some(s)
    }

    fn connect(&mut self, a: u8, b: u8) {
        if a != TRASH && b != TRASH && a != b {
            self.mask[sl(a)] |= 1u64 << (b & 63);
            self.mask[sl(b)] |= 1u64 << (a & 63);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::powerflow::linear::DenseLu;
    use crate::test_rng::Rng;
    use proptest::prelude::*;

    /// Dense matrix (unknowns = nodes without the reference) of the stamps.
    fn dense_matrix(t: &Topology, g: &[f64], leak: f64) -> (Vec<usize>, Vec<Vec<f64>>) {
        let n = t.node_count;
        let unk: Vec<usize> = (0..n)
            .scan(0, |k, i| {
                Some(if i == t.reference {
                    usize::MAX
                } else {
                    *k += 1;
                    *k - 1
                })
            })
            .collect();
        let m = n - 1;
        let mut a = vec![vec![0.0; m]; m];
        for (i, row) in a.iter_mut().enumerate() {
            row[i] = leak;
        }
        let mut add = |r: u32, c: u32, v: f64| {
            let (r, c) = (unk[r as usize], unk[c as usize]);
            if r != usize::MAX && c != usize::MAX {
                a[r][c] += v;
            }
        };
        for (e, &[x, y]) in t.two.iter().enumerate() {
            add(x, x, g[e]);
            add(y, y, g[e]);
            add(x, y, -g[e]);
            add(y, x, -g[e]);
        }
        for (c, &[ip, in_, op, on]) in t.coupling.iter().enumerate() {
            let gx = g[t.two.len() + c];
            add(ip, op, gx);
            add(ip, on, -gx);
            add(in_, op, -gx);
            add(in_, on, gx);
        }
        (unk, a)
    }

    /// Checks a solution `x` of `J x = rhs` (`J` from `g` and `leak`) against the dense
    /// matrix: a small residual (backward stability) and, where the dense LU solves the
    /// system, the same solution.
    fn assert_matches_dense(t: &Topology, g: &[f64], leak: f64, rhs: &[f64], x: &[f64]) {
        let (unk, a) = dense_matrix(t, g, leak);
        let m = a.len();
        // Residual of the solution.
        let (mut res, mut scale) = (0.0f64, 0.0f64);
        let xmax = x.iter().fold(0.0f64, |s, v| s.max(v.abs()));
        for i in 0..t.node_count {
            let ui = unk[i];
            if ui == usize::MAX {
                continue;
            }
            let mut s = -rhs[i];
            let mut row = 0.0;
            for j in 0..t.node_count {
                let uj = unk[j];
                if uj != usize::MAX {
                    s += a[ui][uj] * x[j];
                    row += a[ui][uj].abs();
                }
            }
            res = res.max(s.abs());
            scale = scale.max(row * xmax + rhs[i].abs());
        }
        assert!(res <= 1e-9 * scale, "residual {res} vs scale {scale}");
        // Against the dense LU.
        let mut d = DenseLu::default();
        d.set_size(m);
        let mut vals = vec![0.0; d.value_len()];
        for r in 0..m {
            for c in 0..m {
                vals[d.slot(r, c)] = a[r][c];
            }
        }
        let mut y: Vec<f64> = (0..t.node_count)
            .filter(|&i| i != t.reference)
            .map(|i| rhs[i])
            .collect();
        if d.solve(&vals, &mut y).is_ok() {
            let ymax = y.iter().fold(0.0f64, |s, v| s.max(v.abs()));
            for i in 0..t.node_count {
                if unk[i] != usize::MAX {
                    let (p, q) = (x[i], y[unk[i]]);
                    // Loose: the conditioning of a random system is unknown; the residual
                    // test above is the sharp one.
                    assert!(
                        (p - q).abs() <= 1e-6 * ymax.max(1e-300) + 1e-9 * scale,
                        "{p} vs {q}"
                    );
                }
            }
        }
    }

    /// Solves with the structured LU and checks against the dense LU: a small residual
    /// (backward stability) and, for a well-conditioned system, the same solution.
    /// Returns false when the structured LU asked for pivoting.
    fn check_against_dense(t: &Topology, g: &[f64], leak: f64, rhs: &[f64]) -> bool {
        let mut lu = StructuredLu::default();
        lu.analyse(t).expect("front fits");
        let mut x = rhs.to_vec();
        x[t.reference] = 0.0;
        if lu.factor_solve(g, leak, &mut x).is_err() {
            return false;
        }
        assert_eq!(x[t.reference], 0.0);
        assert_matches_dense(t, g, leak, rhs, &x);
        true
    }

    /// Random meshed network: a spanning tree plus extra branches, trains (negative and
    /// positive slopes) between random nodes, a few substations and converters
    /// (unsymmetric couplings).
    fn random_system(seed: u64) -> (Topology, Vec<f64>, Vec<f64>) {
        let mut r = Rng(seed | 1);
        let n = 2 + r.below(40);
        let mut t = Topology {
            node_count: n,
            reference: r.below(n),
            ..Default::default()
        };
        let mut g = Vec::new();
        for k in 1..n {
            t.two.push([k as u32, r.below(k) as u32]);
            g.push(r.range(0.1, 1e3));
        }
        for _ in 0..r.below(n) {
            t.two.push([r.below(n) as u32, r.below(n) as u32]);
            g.push(r.range(0.1, 1e3));
        }
        t.branches = t.two.len();
        for _ in 0..r.below(4) {
            t.two.push([r.below(n) as u32, t.reference as u32]);
            g.push(r.range(10.0, 100.0));
        }
        t.free.0 = t.two.len();
        for _ in 0..r.below(n + 1) {
            t.two.push([r.below(n) as u32, r.below(n) as u32]);
            // Constant-power slopes -P/V^2 and positive slopes.
            g.push(r.range(-3.0, 2.0));
        }
        t.free.1 = t.two.len();
        let nc = if n >= 4 { r.below(3) } else { 0 };
        let mut cpl = Vec::new();
        for _ in 0..nc {
            let ip = r.below(n);
            let op = (ip + 1 + r.below(n - 1)) % n;
            let (in_, on) = (t.reference, t.reference);
            t.two.push([op as u32, on as u32]);
            g.push(r.range(20.0, 100.0));
            t.two.push([ip as u32, in_ as u32]);
            g.push(r.range(-0.01, 0.01));
            cpl.push((
                [ip as u32, in_ as u32, op as u32, on as u32],
                r.range(-0.5, 0.5),
            ));
        }
        for (c, gx) in cpl {
            t.coupling.push(c);
            g.push(gx);
        }
        let rhs = (0..n).map(|_| r.range(-1e3, 1e3)).collect();
        (t, g, rhs)
    }

    /// Factors a system with one right-hand side and solves a second one (and the first
    /// again) with the stored factors: both match the factorisation's own solution of
    /// that right-hand side, up to rounding, and hence the dense LU (checked by
    /// `check_against_dense`). False when the structured LU asked for pivoting.
    fn check_solve_factored(t: &Topology, g: &[f64], leak: f64, rhs: &[f64], seed: u64) -> bool {
        if !check_against_dense(t, g, leak, rhs) {
            return false;
        }
        let mut r = Rng(seed.rotate_left(17) | 1);
        let rhs2: Vec<f64> = (0..t.node_count).map(|_| r.range(-1e3, 1e3)).collect();
        let mut lu = StructuredLu::default();
        lu.analyse(t).unwrap();
        let mut x = rhs.to_vec();
        x[t.reference] = 0.0;
        lu.factor_solve(g, leak, &mut x).unwrap();
        let mut y = rhs2.clone();
        y[t.reference] = 0.0;
        lu.solve_factored(&mut y).unwrap();
        assert_eq!(y[t.reference], 0.0);
        // A fresh factorisation with rhs2 gives the same solution.
        let mut lu2 = StructuredLu::default();
        lu2.analyse(t).unwrap();
        let mut z = rhs2.clone();
        z[t.reference] = 0.0;
        lu2.factor_solve(g, leak, &mut z).unwrap();
        let zmax = z.iter().fold(0.0f64, |s, v| s.max(v.abs()));
        for i in (0..t.node_count).filter(|&i| i != t.reference) {
            assert!((y[i] - z[i]).abs() <= 1e-12 * zmax, "{} vs {}", y[i], z[i]);
        }
        // And the first rhs again.
        let mut w = rhs.to_vec();
        w[t.reference] = 0.0;
        lu.solve_factored(&mut w).unwrap();
        let xmax = x.iter().fold(0.0f64, |s, v| s.max(v.abs()));
        for i in 0..t.node_count {
            assert!((w[i] - x[i]).abs() <= 1e-12 * xmax, "{} vs {}", w[i], x[i]);
        }
        true
    }

    /// `check_against_dense` of the second right-hand side too, through `solve_factored`
    /// compared with the dense LU directly.
    fn check_solve_factored_dense(t: &Topology, g: &[f64], leak: f64, rhs2: &[f64]) {
        let mut lu = StructuredLu::default();
        lu.analyse(t).unwrap();
        let mut x: Vec<f64> = rhs2.iter().map(|v| v * 0.5 - 1.0).collect();
        x[t.reference] = 0.0;
        if lu.factor_solve(g, leak, &mut x).is_err() {
            assert_eq!(lu.solve_factored(&mut x), Err(NeedPivoting::NotFactored));
            return;
        }
        let mut y = rhs2.to_vec();
        y[t.reference] = 0.0;
        lu.solve_factored(&mut y).unwrap();
        assert_matches_dense(t, g, leak, rhs2, &y);
    }

    /// Both `solve_factored` checks on one random system: against a fresh factorisation
    /// (`rhs`), and against the dense LU with a second right-hand side drawn from `seed`.
    fn check_solve_factored_both((t, g, rhs): (Topology, Vec<f64>, Vec<f64>), seed: u64) {
        let mut r = Rng(seed ^ 0x9e37_79b9_7f4a_7c15 | 1);
        let rhs2: Vec<f64> = (0..t.node_count).map(|_| r.range(-1e3, 1e3)).collect();
        check_solve_factored(&t, &g, 1e-8, &rhs, seed);
        check_solve_factored_dense(&t, &g, 1e-8, &rhs2);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        /// Solving with the stored factors of a random meshed system matches a fresh
        /// factorisation and the dense LU.
        #[test]
        fn solve_factored_matches_on_random_systems(seed in any::<u64>()) {
            check_solve_factored_both(random_system(seed), seed);
        }

        /// The same on random lines (ladder sweeps).
        #[test]
        fn solve_factored_matches_on_lines(seed in any::<u64>()) {
            check_solve_factored_both(random_line_system(seed), seed);
        }

        /// The same on random ideal-return lines (chain sweeps): factorisation and solve
        /// match the dense LU.
        #[test]
        fn chains_match_dense_lu(seed in any::<u64>()) {
            check_solve_factored_both(random_ideal_return_line(seed), seed);
        }
    }

    /// Without a valid factorisation of the current analysis there is nothing to solve
    /// with: before any, after a failed one, after a re-analysis.
    #[test]
    fn solve_factored_needs_factors() {
        let t = Topology {
            node_count: 3,
            reference: 0,
            two: vec![[1, 2], [1, 0], [2, 0]],
            coupling: vec![],
            branches: 1,
            free: (1, 3),
        };
        let mut lu = StructuredLu::default();
        lu.analyse(&t).unwrap();
        let mut b = vec![0.0, 1.0, 2.0];
        assert_eq!(lu.solve_factored(&mut b), Err(NeedPivoting::NotFactored));
        lu.factor_solve(&[1.0, 1.0, 1.0], 0.0, &mut b).unwrap();
        let mut c = vec![0.0, 1.0, 2.0];
        lu.solve_factored(&mut c).unwrap();
        assert!((c[1] - 4.0 / 3.0).abs() < 1e-14 && (c[2] - 5.0 / 3.0).abs() < 1e-14);
        // Unchanged topology: the factors stay valid.
        lu.analyse(&t).unwrap();
        lu.solve_factored(&mut c).unwrap();
        // A failed factorisation (zero pivot) invalidates them.
        assert_eq!(
            lu.factor_solve(&[1.0, -1.0, -1.0], 0.0, &mut b),
            Err(NeedPivoting::SmallPivot)
        );
        assert_eq!(lu.solve_factored(&mut c), Err(NeedPivoting::NotFactored));
        lu.factor_solve(&[1.0, 1.0, 1.0], 0.0, &mut b).unwrap();
        lu.solve_factored(&mut c).unwrap();
        // So does a new analysis.
        let mut t2 = t.clone();
        t2.two.swap(1, 2);
        lu.analyse(&t2).unwrap();
        assert_eq!(lu.solve_factored(&mut c), Err(NeedPivoting::NotFactored));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        /// The structured LU solves random meshed systems (indefinite, unsymmetric) like
        /// the dense LU, or asks for pivoting.
        #[test]
        fn matches_dense_lu_on_random_systems(seed in any::<u64>()) {
            let (t, g, rhs) = random_system(seed);
            check_against_dense(&t, &g, 1e-8, &rhs);
        }
    }

    /// Most random systems do not need the fallback (the diagonal pivots are fine).
    #[test]
    fn random_systems_rarely_need_pivoting() {
        let mut ok = 0;
        for seed in 0..400 {
            let (t, g, rhs) = random_system(seed);
            ok += usize::from(check_against_dense(&t, &g, 1e-8, &rhs));
        }
        assert!(ok >= 360, "{ok} of 400 solved without pivoting");
    }

    /// Envelope rows wider than the unrolled kernels (a hub with many spokes, each
    /// spoke also tied to the next) solve like the dense LU; wider than [`CAP`], the
    /// analysis refuses them.
    #[test]
    fn wide_envelope_rows_match_dense() {
        let star = |spokes: u32| {
            let mut t = Topology {
                node_count: spokes as usize + 2,
                reference: 0,
                ..Default::default()
            };
            for k in 0..spokes {
                t.two.push([1, 2 + k]);
                t.two.push([2 + k, 2 + (k + 1) % spokes]);
            }
            t.branches = t.two.len();
            t.free = (t.two.len(), t.two.len());
            for k in 0..spokes {
                t.two.push([2 + k, 0]);
            }
            t.two.push([1, 0]);
            t
        };
        for spokes in [12, 30, 62] {
            let t = star(spokes);
            let mut r = Rng(u64::from(spokes));
            let g: Vec<f64> = (0..t.two.len()).map(|_| r.range(1.0, 50.0)).collect();
            let rhs: Vec<f64> = (0..t.node_count).map(|_| r.range(-1e3, 1e3)).collect();
            let mut lu = StructuredLu::default();
            lu.analyse(&t).unwrap();
            assert!(lu.env_ok && lu.max_fill_degree() > 10, "{spokes} spokes");
            assert!(check_against_dense(&t, &g, 1e-8, &rhs));
            assert!(check_solve_factored(&t, &g, 1e-8, &rhs, u64::from(spokes)));
        }
        let mut lu = StructuredLu::default();
        assert_eq!(lu.analyse(&star(70)), Err(NeedPivoting::TooWide));
    }

    /// A zero diagonal pivot (in the analysed order) is detected, not divided by.
    #[test]
    fn zero_pivot_asks_for_pivoting() {
        // Nodes 1, 2 (0 = reference): a branch 1-2 (g = 1) and devices 1-0, 2-0 of
        // slope -1 cancel both diagonals: a = [[0, -1], [-1, 0]], regular but only with
        // a row exchange.
        let t = Topology {
            node_count: 3,
            reference: 0,
            two: vec![[1, 2], [1, 0], [2, 0]],
            coupling: vec![],
            branches: 1,
            free: (1, 3),
        };
        let g = [1.0, -1.0, -1.0];
        let mut lu = StructuredLu::default();
        lu.analyse(&t).unwrap();
        let mut b = vec![0.0, 1.0, 2.0];
        assert_eq!(
            lu.factor_solve(&g, 0.0, &mut b),
            Err(NeedPivoting::SmallPivot)
        );
        // The workspace is clean afterwards: a regular system solves.
        let g = [1.0, 1.0, 1.0];
        let mut b = vec![0.0, 1.0, 2.0];
        lu.factor_solve(&g, 0.0, &mut b).unwrap();
        // [[2, -1], [-1, 2]] x = [1, 2]: x = [4/3, 5/3].
        assert!((b[1] - 4.0 / 3.0).abs() < 1e-14 && (b[2] - 5.0 / 3.0).abs() < 1e-14);
    }

    /// Double-track line (the benchmark's layout): substations every `spacing` nodes
    /// joining both tracks' contact lines at the busbar and bonding the rails; `per`
    /// trains per track and section, each with its own contact and rail node.
    fn double_track(sections: usize, per: usize) -> Topology {
        let ns = sections + 1;
        let mut t = Topology {
            node_count: 2 * ns,
            reference: 1,
            ..Default::default()
        };
        let mut trains = Vec::new();
        for track in 0..2 {
            for s in 0..sections {
                let (mut c, mut r) = (2 * s as u32, 2 * s as u32 + 1);
                for k in 0..per {
                    // Interleave the node numbers of both tracks and sections.
                    let _ = (track, k);
                    let (tc, tr) = (t.node_count as u32, t.node_count as u32 + 1);
                    t.node_count += 2;
                    t.two.push([c, tc]);
                    t.two.push([r, tr]);
                    trains.push([tc, tr]);
                    (c, r) = (tc, tr);
                }
                t.two.push([c, 2 * (s as u32 + 1)]);
                t.two.push([r, 2 * (s as u32 + 1) + 1]);
            }
        }
        with_trains_and_substations(t, trains, ns)
    }

    /// `t` with its conductors so far, then `trains` (the free elements), then a
    /// substation between nodes 2s and 2s + 1 for each of the `ns` fixed points.
    fn with_trains_and_substations(mut t: Topology, trains: Vec<[u32; 2]>, ns: usize) -> Topology {
        t.branches = t.two.len();
        t.free.0 = t.two.len();
        t.two.extend(trains);
        t.free.1 = t.two.len();
        for s in 0..ns as u32 {
            t.two.push([2 * s, 2 * s + 1]);
        }
        t
    }

    /// The front of a double-track line does not grow with the number of trains or
    /// sections: the fill per node is bounded, so a factorisation costs O(nodes).
    #[test]
    fn front_is_bounded_on_double_track_lines() {
        let mut widths = Vec::new();
        for (sections, per) in [(8, 1), (8, 3), (8, 25), (40, 3), (200, 3)] {
            let t = double_track(sections, per);
            let mut lu = StructuredLu::default();
            lu.analyse(&t).unwrap();
            assert_eq!(lu.unknowns(), t.node_count - 1);
            // Every train's two nodes are eliminated in a ladder sweep.
            assert_eq!(lu.ladder_unknowns(), 4 * sections * per);
            let fill = lu.fill_entries() as f64 / lu.unknowns() as f64;
            widths.push((lu.max_fill_degree(), fill));
            // And it solves: conductors of 20 S (a contact line segment of 0.5 km),
            // substations of 33 S, trains at -1.5 S (4 MW at 1630 V).
            let mut g = vec![20.0; t.two.len()];
            for x in &mut g[t.free.0..t.free.1] {
                *x = -1.5;
            }
            for x in &mut g[t.free.1..] {
                *x = 33.0;
            }
            let rhs: Vec<f64> = (0..t.node_count).map(|i| (i % 7) as f64 - 3.0).collect();
            if t.node_count <= 400 {
                assert!(check_against_dense(&t, &g, 1e-8, &rhs));
            } else {
                let mut x = rhs.clone();
                x[t.reference] = 0.0;
                lu.factor_solve(&g, 1e-8, &mut x).unwrap();
                assert!(x.iter().all(|v| v.is_finite()));
            }
        }
        for &(w, fill) in &widths {
            assert!(w <= 6 && fill <= 5.0, "{widths:?}");
        }
    }

    /// On a double-track line the breadth-first order makes the envelope exactly the
    /// fill of a sparse elimination in that order (each pivot's fill neighbours are the
    /// next steps), so the envelope kernel does no arithmetic on zeros.
    #[test]
    fn envelope_is_the_fill_on_double_track_lines() {
        for (sections, per) in [(8, 0), (8, 1), (8, 3), (40, 3), (200, 1)] {
            let t = double_track(sections, per);
            let mut lu = StructuredLu::default();
            lu.analyse(&t).unwrap();
            assert!(lu.env_ok);
            let steps = lu.var.len();
            let envelope = lu.env_row[steps] as usize - steps;
            // The front simulation of the same order counts the fill exactly.
            lu.node_info(&t);
            lu.find_ladders(&t);
            lu.junction_level(&t).unwrap();
            assert_eq!(lu.var.len(), steps);
            assert_eq!(envelope, lu.nbr_slot.len(), "{sections} sections x {per}");
        }
    }

    /// Random double-track lines: random train counts per track and section (0 to 4),
    /// random conductances, train slopes of either sign, sometimes a rail cross-bond
    /// in the middle of a section (its nodes become junctions), sometimes a train
    /// between a contact node and the reference (a chain, not a ladder).
    #[allow(clippy::needless_range_loop)]
    fn random_line_system(seed: u64) -> (Topology, Vec<f64>, Vec<f64>) {
        let mut r = Rng(seed | 1);
        let sections = 1 + r.below(6);
        let ns = sections + 1;
        let mut t = Topology {
            node_count: 2 * ns,
            reference: 1,
            ..Default::default()
        };
        let (mut gb, mut trains, mut gt) = (Vec::new(), Vec::new(), Vec::new());
        let mut mid_rail = vec![[u32::MAX; 2]; sections];
        for track in 0..2 {
            for s in 0..sections {
                let (mut c, mut rl) = (2 * s as u32, 2 * s as u32 + 1);
                let per = r.below(5);
                for k in 0..per {
                    let (tc, tr) = (t.node_count as u32, t.node_count as u32 + 1);
                    t.node_count += 2;
                    t.two.push([c, tc]);
                    gb.push(r.range(5.0, 200.0));
                    t.two.push([rl, tr]);
                    gb.push(r.range(30.0, 2000.0));
                    if r.unit() < 0.1 {
                        trains.push([tc, t.reference as u32]);
                    } else {
                        trains.push([tc, tr]);
                    }
                    gt.push(r.range(-3.0, 2.0));
                    if k == per / 2 {
                        mid_rail[s][track] = tr;
                    }
                    (c, rl) = (tc, tr);
                }
                t.two.push([c, 2 * (s as u32 + 1)]);
                gb.push(r.range(5.0, 200.0));
                t.two.push([rl, 2 * (s as u32 + 1) + 1]);
                gb.push(r.range(30.0, 2000.0));
            }
        }
        let subs = (0..ns as u32).map(|s| [2 * s, 2 * s + 1]).collect();
        finish_random_line(t, &mid_rail, (trains, subs), (gb, gt), &mut r)
    }

    /// The end of a random line: `t` holds its conductors (conductances `gb`); a
    /// cross-bond (100 to 1000 S) between the two nodes of each `bonds` entry with
    /// both set, with probability 0.3; then the trains (free elements, slopes `gt`)
    /// and the substations (10 to 100 S), and a random right-hand side.
    fn finish_random_line(
        mut t: Topology,
        bonds: &[[u32; 2]],
        (trains, subs): (Vec<[u32; 2]>, Vec<[u32; 2]>),
        (mut gb, gt): (Vec<f64>, Vec<f64>),
        r: &mut Rng,
    ) -> (Topology, Vec<f64>, Vec<f64>) {
        for m in bonds {
            if m[0] != u32::MAX && m[1] != u32::MAX && r.unit() < 0.3 {
                t.two.push([m[0], m[1]]);
                gb.push(r.range(100.0, 1000.0));
            }
        }
        t.branches = t.two.len();
        t.free.0 = t.two.len();
        t.two.extend(trains);
        t.free.1 = t.two.len();
        let ns = subs.len();
        t.two.extend(subs);
        let mut g = gb;
        g.extend(gt);
        g.extend((0..ns).map(|_| r.range(10.0, 100.0)));
        let rhs = (0..t.node_count).map(|_| r.range(-1e3, 1e3)).collect();
        (t, g, rhs)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        /// Ladder sweeps (and the chains and junctions around them) match the dense LU.
        #[test]
        fn ladders_match_dense_lu(seed in any::<u64>()) {
            let (t, g, rhs) = random_line_system(seed);
            check_against_dense(&t, &g, 1e-8, &rhs);
        }
    }

    /// Random lines are eliminated mostly by ladder sweeps and rarely need pivoting.
    #[test]
    fn random_lines_use_ladders() {
        let (mut ok, mut ladder, mut total) = (0, 0, 0);
        for seed in 0..300 {
            let (t, g, rhs) = random_line_system(seed);
            ok += usize::from(check_against_dense(&t, &g, 1e-8, &rhs));
            let mut lu = StructuredLu::default();
            lu.analyse(&t).unwrap();
            // Symmetric (no converter couplings): solved on the envelope.
            assert!(lu.env_ok);
            ladder += lu.ladder_unknowns();
            total += lu.unknowns();
        }
        assert!(ok >= 270, "{ok} of 300 solved without pivoting");
        // A section with a train to the reference or a rail-only cross-bond (one chain
        // meets a junction where the other goes on) is eliminated node by node; the
        // regular sections (about half of the unknowns here) are swept as ladders.
        assert!(
            ladder * 10 >= total * 4,
            "{ladder} of {total} unknowns in ladders"
        );
    }

    /// Double-track line with an ideal return (the rails merged into the reference,
    /// node 0): substation busbars 1..=sections + 1 joining both tracks' contact lines,
    /// `per` trains per track and section, each one contact node with its train to the
    /// reference.
    fn ideal_return_line(sections: usize, per: usize) -> Topology {
        let ns = sections + 1;
        let mut t = Topology {
            node_count: 1 + ns,
            reference: 0,
            ..Default::default()
        };
        let mut trains = Vec::new();
        for _track in 0..2 {
            for s in 1..=sections as u32 {
                let mut c = s;
                for _ in 0..per {
                    let tc = t.node_count as u32;
                    t.node_count += 1;
                    t.two.push([c, tc]);
                    trains.push([tc, 0]);
                    c = tc;
                }
                t.two.push([c, s + 1]);
            }
        }
        t.branches = t.two.len();
        t.free.0 = t.two.len();
        t.two.extend(trains);
        t.free.1 = t.two.len();
        t.two.extend((1..=ns as u32).map(|s| [s, 0]));
        t
    }

    /// Regression (perf18's side finding): with an ideal return every train was a
    /// scalar step of the junction level, whose envelope grew with the trains per
    /// section (fill degree 12 at 40 trains on 20 km, 28 at 100) until it no longer fit
    /// and every factorisation fell back to the general LU (400 trains). As chains
    /// they are swept like ladders: the fill per node stays bounded.
    #[test]
    fn ideal_return_trains_are_swept_as_chains() {
        for (sections, per) in [(8, 1), (8, 3), (8, 25), (6, 34), (40, 3), (200, 3)] {
            let t = ideal_return_line(sections, per);
            let mut lu = StructuredLu::default();
            lu.analyse(&t).unwrap();
            assert!(lu.env_ok);
            assert_eq!(lu.unknowns(), t.node_count - 1);
            assert_eq!(lu.ladder_unknowns(), 2 * sections * per);
            assert!(lu.max_fill_degree() <= 4, "{sections} x {per}");
            assert!(lu.fill_entries() <= 3 * lu.unknowns(), "{sections} x {per}");
            // Contact segments of 20 S, trains at -1.5 S, substations of 33 S.
            let mut g = vec![20.0; t.two.len()];
            g[t.free.0..t.free.1].fill(-1.5);
            g[t.free.1..].fill(33.0);
            let rhs: Vec<f64> = (0..t.node_count).map(|i| (i % 7) as f64 - 3.0).collect();
            if t.node_count <= 500 {
                assert!(check_against_dense(&t, &g, 1e-8, &rhs));
                assert!(check_solve_factored(&t, &g, 1e-8, &rhs, sections as u64));
            } else {
                let mut x = rhs.clone();
                x[t.reference] = 0.0;
                lu.factor_solve(&g, 1e-8, &mut x).unwrap();
                assert!(x.iter().all(|v| v.is_finite()));
            }
        }
    }

    /// Random ideal-return lines: random trains per track and section (0 to 5), random
    /// conductances and train slopes of either sign; sometimes a cross-bond between the
    /// two contact lines in a section (its nodes become junctions), sometimes two trains
    /// at one node or a train to a busbar instead of the reference (the chain breaks
    /// there: those sections go node by node).
    #[allow(clippy::needless_range_loop)]
    fn random_ideal_return_line(seed: u64) -> (Topology, Vec<f64>, Vec<f64>) {
        let mut r = Rng(seed | 1);
        let sections = 1 + r.below(6);
        let ns = sections + 1;
        let mut t = Topology {
            node_count: 1 + ns,
            reference: 0,
            ..Default::default()
        };
        let (mut gb, mut trains, mut gt) = (Vec::new(), Vec::new(), Vec::new());
        let mut mid = vec![[u32::MAX; 2]; sections];
        for track in 0..2 {
            for s in 1..=sections as u32 {
                let mut c = s;
                let per = r.below(6);
                for k in 0..per {
                    let tc = t.node_count as u32;
                    t.node_count += 1;
                    t.two.push([c, tc]);
                    gb.push(r.range(5.0, 200.0));
                    let to = if r.unit() < 0.05 { s } else { 0 };
                    trains.push([tc, to]);
                    gt.push(r.range(-3.0, 2.0));
                    if r.unit() < 0.05 {
                        trains.push([0, tc]);
                        gt.push(r.range(-3.0, 2.0));
                    }
                    if k == per / 2 {
                        mid[s as usize - 1][track] = tc;
                    }
                    c = tc;
                }
                t.two.push([c, s + 1]);
                gb.push(r.range(5.0, 200.0));
            }
        }
        let subs = (1..=ns as u32).map(|s| [s, 0]).collect();
        finish_random_line(t, &mid, (trains, subs), (gb, gt), &mut r)
    }

    /// Random ideal-return lines are eliminated mostly by chain sweeps.
    #[test]
    fn random_ideal_return_lines_use_chains() {
        let (mut ok, mut swept, mut total) = (0, 0, 0);
        for seed in 0..300 {
            let (t, g, rhs) = random_ideal_return_line(seed);
            ok += usize::from(check_against_dense(&t, &g, 1e-8, &rhs));
            let mut lu = StructuredLu::default();
            lu.analyse(&t).unwrap();
            assert!(lu.env_ok);
            assert!(lu.ladders.iter().all(|l| l.chain));
            swept += lu.ladder_unknowns();
            total += lu.unknowns();
        }
        assert!(ok >= 270, "{ok} of 300 solved without pivoting");
        assert!(
            swept * 10 >= total * 5,
            "{swept} of {total} unknowns in chains"
        );
    }

    /// Everything an analysis computes (incidences, ladders, the junction level's key,
    /// order, front and envelope), for comparing two analyses of one topology.
    fn analysis_dump(lu: &StructuredLu) -> String {
        format!(
            "{:?}",
            (
                (&lu.node, &lu.ladders, &lu.pairs, &lu.rkey, lu.too_wide),
                (&lu.items, &lu.var, &lu.piv, &lu.nbr_off, &lu.nbr_slot),
                (&lu.nbr_var, &lu.asm_off, &lu.asm, &lu.cpl_off, &lu.cpl),
                (
                    &lu.ladder_slots,
                    lu.env_ok,
                    &lu.env_row,
                    &lu.env_asm,
                    &lu.env_lad
                ),
            )
        )
    }

    /// A changed topology is re-analysed, an unchanged one is not.
    #[test]
    fn analysis_does_not_depend_on_earlier_ones() {
        // The scratch vectors are reused from one analysis to the next: the result must
        // equal a fresh analysis of the same topology.
        let dump = analysis_dump;
        let mut seq = StructuredLu::default();
        for seed in 0..60u64 {
            let t = match seed % 4 {
                0 => random_system(seed).0,
                1 => random_ideal_return_line(seed).0,
                _ => random_line_system(seed).0,
            };
            let r1 = seq.analyse(&t);
            let mut fresh = StructuredLu::default();
            let r2 = fresh.analyse(&t);
            assert_eq!(r1, r2, "seed {seed}");
            assert_eq!(dump(&seq), dump(&fresh), "seed {seed}");
        }
    }

    /// A double-track line with trains that move between steps, as the supply
    /// assembles it: fixed points (substations shared by both tracks, sometimes a rail
    /// cross-bond between the tracks in a section), trains in chainage order on each
    /// chain, some running past others or wrapping round to the start; a train's rail
    /// side is the reference with probability `to_reference` (a chain of single nodes
    /// where all of a section's trains on a track are so), now and then a train stands
    /// exactly at a fixed point (the chain passes it as a zero-length segment).
    /// Trains keep their node numbers, so only conductors change from step to step.
    fn moving_line(seed: u64, step: usize, to_reference: f64) -> Topology {
        let mut r = Rng(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1);
        let sections = 1 + r.below(5);
        let ns = sections + 1;
        let length = sections as f64;
        let n_trains = r.below(4 * sections + 3);
        let bond = (0..sections).map(|_| r.unit() < 0.3).collect::<Vec<_>>();
        let mut t = Topology {
            node_count: 2 * ns,
            reference: 1,
            ..Default::default()
        };
        // (position, contact node, rail node or NONE) per track.
        let mut along: [Vec<(f64, u32, u32)>; 2] = [Vec::new(), Vec::new()];
        for (track, a) in along.iter_mut().enumerate() {
            a.extend((0..ns).map(|s| (s as f64, 2 * s as u32, 2 * s as u32 + 1)));
            for (s, &b) in bond.iter().enumerate() {
                if b {
                    let c = t.node_count as u32;
                    t.node_count += 2;
                    a.push((s as f64 + 0.5, c, c + 1));
                    let _ = track;
                }
            }
        }
        let mut bonds = Vec::new();
        for (s, &b) in bond.iter().enumerate() {
            if b {
                let rail = |track: usize| {
                    along[track]
                        .iter()
                        .find(|p| p.0 == s as f64 + 0.5)
                        .map(|p| p.2)
                        .unwrap()
                };
                bonds.push([rail(0), rail(1)]);
            }
        }
        let mut trains = Vec::new();
        for k in 0..n_trains {
            let track = k % 2;
            let x0 = r.range(0.0, length);
            let v = r.range(0.002, 0.08) * if track == 0 { 1.0 } else { -1.0 };
            let to_reference = r.unit() < to_reference;
            let at_point = r.unit() < 0.05;
            let x = if at_point {
                (x0 + v * step as f64).rem_euclid(length).round()
            } else {
                (x0 + v * step as f64).rem_euclid(length)
            };
            let (c, rl) = (t.node_count as u32, t.node_count as u32 + 1);
            t.node_count += 2;
            if to_reference {
                along[track].push((x, c, NONE));
                trains.push([c, t.reference as u32]);
            } else {
                along[track].push((x, c, rl));
                trains.push([c, rl]);
            }
        }
        for a in &mut along {
            a.sort_by(|p, q| p.0.total_cmp(&q.0).then(p.1.cmp(&q.1)));
            for w in a.windows(2) {
                t.two.push([w[0].1, w[1].1]);
            }
            let rails: Vec<u32> = a.iter().map(|p| p.2).filter(|&x| x != NONE).collect();
            for w in rails.windows(2) {
                t.two.push([w[0], w[1]]);
            }
        }
        t.two.extend(bonds);
        with_trains_and_substations(t, trains, ns)
    }

    /// Regression guard of the patched analysis (`patch_ladders`): along runs of
    /// moving trains, an analysis that patches the last one's ladders equals a fresh
    /// analysis of the same topology, incidences, ladders, junction level and
    /// factorisation, bit for bit.
    #[test]
    fn patched_analysis_equals_a_fresh_one_as_trains_move() {
        let (patches, level_keys, analyses) = patched_equals_fresh(0.05);
        // Most re-analyses patch (941 of 1,426 when written; the others change more
        // conductors than a patch is worth on these small lines), some with only the
        // ladders' ends to rewrite in the junction level's key (356: these trains empty
        // and fill sections often).
        assert!(patches * 2 > analyses, "{patches} of {analyses} patched");
        assert!(
            level_keys * 3 > patches,
            "{level_keys} of {patches} patched keys"
        );
    }

    /// The same with nine trains in ten returning to the reference: the patched
    /// analysis also redoes the chains (see [`Ladder`]) near the changes exactly.
    #[test]
    fn patched_analysis_equals_a_fresh_one_with_ideal_returns() {
        let (patches, _, analyses) = patched_equals_fresh(0.9);
        assert!(patches * 2 > analyses, "{patches} of {analyses} patched");
    }

    /// Runs of [`moving_line`]: each analysis of a sequence equals a
    /// fresh one, factorisation included, bit for bit. Returns the patches, the
    /// patched junction-level keys and the analyses.
    fn patched_equals_fresh(to_reference: f64) -> (u64, u64, u64) {
        let dump = analysis_dump;
        let (mut patches, mut level_keys, mut analyses) = (0, 0, 0);
        let mut chains = 0;
        for seed in 0..40u64 {
            let mut seq = StructuredLu::default();
            for step in 0..120 {
                let t = moving_line(seed, step, to_reference);
                let (before, keys) = (seq.ladder_patches, seq.level_keys_patched);
                let r1 = seq.analyse(&t);
                let mut fresh = StructuredLu::default();
                let r2 = fresh.analyse(&t);
                assert_eq!(r1, r2, "seed {seed} step {step}");
                assert_eq!(seq.node, fresh.node, "seed {seed} step {step}");
                assert_eq!(
                    format!("{:?}", (&seq.ladders, &seq.pairs)),
                    format!("{:?}", (&fresh.ladders, &fresh.pairs)),
                    "seed {seed} step {step}"
                );
                assert_eq!(seq.rkey, fresh.rkey, "seed {seed} step {step}");
                assert_eq!(dump(&seq), dump(&fresh), "seed {seed} step {step}");
                patches += seq.ladder_patches - before;
                level_keys += seq.level_keys_patched - keys;
                chains += seq.ladders.iter().filter(|l| l.chain).count();
                if r1.is_ok() {
                    let mut g = Rng(seed * 1000 + step as u64 + 1);
                    let gv: Vec<f64> = (0..t.two.len()).map(|_| g.range(1.0, 50.0)).collect();
                    let rhs: Vec<f64> = (0..t.node_count).map(|_| g.range(-1e3, 1e3)).collect();
                    let (mut b1, mut b2) = (rhs.clone(), rhs);
                    let f1 = seq.factor_solve(&gv, 1e-8, &mut b1);
                    let f2 = fresh.factor_solve(&gv, 1e-8, &mut b2);
                    assert_eq!(f1, f2, "seed {seed} step {step}");
                    let bits = |b: &[f64]| b.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(&b1), bits(&b2), "seed {seed} step {step}");
                }
            }
            analyses += seq.analyses;
        }
        if to_reference > 0.5 {
            assert!(chains > 1000, "{chains} chains");
        }
        (patches, level_keys, analyses)
    }

    /// The junction levels kept for later analyses (`level_cache`): an analysis that
    /// takes its junction level from the cache equals a fresh one.
    #[test]
    fn junction_level_from_the_cache_equals_a_fresh_analysis() {
        let dump = analysis_dump;
        let mut seq = StructuredLu::default();
        // Each system comes back after four others.
        for k in 0..40u64 {
            let t = random_line_system(k % 5).0;
            seq.analyse(&t).unwrap();
            let mut fresh = StructuredLu::default();
            fresh.analyse(&t).unwrap();
            assert_eq!(dump(&seq), dump(&fresh), "analysis {k}");
        }
        assert!(seq.junction_levels_reused > 0, "no junction level reused");
    }

    /// Two topologies whose junction levels differ only in their junctions: one
    /// ladder between nodes 0-1 (A) and 2-3 (B), its pair on nodes 4-5 with node 6 on
    /// its own, or on nodes 6-5 with node 4 on its own. Regression: the key of the
    /// junction level did not hold the junctions, so the second analysis reused the
    /// first one's junction level (node 6 a scalar step, node 4 none).
    #[test]
    fn junction_level_is_redone_when_only_the_junctions_change() {
        let ladder = |c: u32, other: u32| {
            let t = Topology {
                node_count: 7,
                reference: 1,
                two: vec![[0, c], [c, 2], [1, 5], [5, 3], [c, 5]],
                coupling: vec![],
                branches: 4,
                free: (4, 5),
            };
            (t, other)
        };
        let mut seq = StructuredLu::default();
        for (t, alone) in [ladder(4, 6), ladder(6, 4)] {
            seq.analyse(&t).unwrap();
            let mut fresh = StructuredLu::default();
            fresh.analyse(&t).unwrap();
            assert_eq!(seq.var, fresh.var);
            assert!(seq.var.contains(&alone), "node {alone} is a junction");
        }
        assert_eq!(seq.junction_levels_reused, 0);
    }

    /// The lanes of `key_hash` cover every word, the tail included, and the length
    /// (trailing zeros).
    #[test]
    fn key_hash_sees_every_word_and_the_length() {
        for n in 0..21u32 {
            let key: Vec<u32> = (0..n).map(|i| i * 7 + 1).collect();
            let h = key_hash(&key);
            for i in 0..key.len() {
                let mut other = key.clone();
                other[i] ^= 1 << (i % 32);
                assert_ne!(key_hash(&other), h, "length {n}, word {i}");
            }
            let mut longer = key.clone();
            longer.push(0);
            assert_ne!(key_hash(&longer), h, "length {n} and a zero");
        }
    }

    #[test]
    fn analysis_is_cached_per_topology() {
        let mut lu = StructuredLu::default();
        let a = double_track(4, 2);
        let mut b = a.clone();
        b.two.swap(0, 1);
        lu.analyse(&a).unwrap();
        lu.analyse(&a).unwrap();
        assert_eq!(lu.analyses, 1);
        lu.analyse(&b).unwrap();
        assert_eq!(lu.analyses, 2);
    }
}
