//! Linear solvers for the Newton step `J d = rhs`.
//!
//! The default solver is the structured LU of `structured.rs`; the two pivoted paths
//! here are the reference and the fallback. Both share one assembly: every matrix entry of the pattern has a slot in a
//! flat `values` array; elements add their conductances to precomputed slots.
//! - dense: row-major `m x m`, hand-written LU with partial pivoting (the independent
//!   reference used in tests, and the fast path for small systems);
//! - sparse: compressed columns, faer's sparse LU with partial pivoting, run
//!   sequentially (`Par::Seq`). The symbolic analysis is cached and reused while the
//!   pattern stays the same (within a solve, and across solves on the same topology).

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::lu::{NumericLu, SymbolicLu, factorize_symbolic_lu};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par};

/// Marker for "no slot" (an entry on the reference node row or column).
pub(crate) const NO_SLOT: usize = usize::MAX;

/// Which linear solver a solve used.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum LinearSolverKind {
    /// Dense LU with partial pivoting.
    Dense,
    /// faer sparse LU.
    Sparse,
    /// Dense up to `SolverParameters::dense_max_unknowns` unknowns, sparse above.
    Auto,
    /// Structure-exploiting sparse LU (the default): an elimination order computed in
    /// O(nodes) from the chains and junctions of the network, diagonal pivots with a
    /// threshold test. A step whose pivot fails the test, or a network whose front is
    /// too wide, is solved with the pivoted LU of `Auto` instead (and reported as
    /// `Dense` or `Sparse`).
    #[default]
    Structured,
}

/// Failure of a factorisation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Singular;

/// Dense LU workspace.
#[derive(Debug, Default)]
pub(crate) struct DenseLu {
    m: usize,
    a: Vec<f64>,
    piv: Vec<usize>,
}

impl DenseLu {
    pub fn slot(&self, row: usize, col: usize) -> usize {
        row * self.m + col
    }

    pub fn set_size(&mut self, m: usize) {
        self.m = m;
    }

    pub fn value_len(&self) -> usize {
        self.m * self.m
    }

    /// Factors `values` (row-major) and solves in place; `rhs` becomes the solution.
    // Not inlined: inlined into `Linear::solve` it kept its bounds checks in the inner
    // loops (`solver_20km_40_trains`, the three solvers, took 23 % more instructions,
    // all in the dense LU; perf10).
    #[inline(never)]
    pub fn solve(&mut self, values: &[f64], rhs: &mut [f64]) -> Result<(), Singular> {
        let m = self.m;
        self.a.clear();
        self.a.extend_from_slice(values);
        self.piv.clear();
        self.piv.extend(0..m);
        let a = &mut self.a;
        for k in 0..m {
            let mut p = k;
            let mut best = a[k * m + k].abs();
            for i in k + 1..m {
                let v = a[i * m + k].abs();
                if v > best {
                    best = v;
                    p = i;
                }
            }
            if !(best > 0.0 && best.is_finite()) {
                return Err(Singular);
            }
            if p != k {
                for j in 0..m {
                    a.swap(k * m + j, p * m + j);
                }
                rhs.swap(k, p);
                self.piv.swap(k, p);
            }
            let pivot = a[k * m + k];
            for i in k + 1..m {
                let l = a[i * m + k] / pivot;
                if l == 0.0 {
                    continue;
                }
                a[i * m + k] = l;
                for j in k + 1..m {
                    a[i * m + j] -= l * a[k * m + j];
                }
                rhs[i] -= l * rhs[k];
            }
        }
        for k in (0..m).rev() {
            let mut s = rhs[k];
            for j in k + 1..m {
                s -= a[k * m + j] * rhs[j];
            }
            rhs[k] = s / a[k * m + k];
        }
        if rhs.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(Singular)
        }
    }
}

/// Sparse LU workspace (compressed sparse columns, faer).
#[derive(Default)]
pub(crate) struct SparseLu {
    m: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    /// Scratch: (col, row) pairs of the pattern being built.
    pairs: Vec<(usize, usize)>,
    prev_col_ptr: Vec<usize>,
    prev_row_idx: Vec<usize>,
    symbolic: Option<SymbolicLu<usize>>,
    numeric: NumericLu<usize, f64>,
    buf: Option<MemBuffer>,
}

impl std::fmt::Debug for SparseLu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SparseLu")
            .field("m", &self.m)
            .field("nnz", &self.row_idx.len())
            .field("has_symbolic", &self.symbolic.is_some())
            .finish()
    }
}

impl SparseLu {
    /// Starts a new pattern of size `m` (the diagonal is always present).
    pub fn begin(&mut self, m: usize) {
        self.m = m;
        self.pairs.clear();
        self.pairs.extend((0..m).map(|k| (k, k)));
    }

    /// Declares a structural entry.
    pub fn add_entry(&mut self, row: usize, col: usize) {
        self.pairs.push((col, row));
    }

    /// Builds the compressed pattern; drops the cached symbolic factorisation if the
    /// pattern changed.
    pub fn finish(&mut self) {
        self.pairs.sort_unstable();
        self.pairs.dedup();
        std::mem::swap(&mut self.col_ptr, &mut self.prev_col_ptr);
        std::mem::swap(&mut self.row_idx, &mut self.prev_row_idx);
        self.col_ptr.clear();
        self.row_idx.clear();
        self.col_ptr.push(0);
        let mut k = 0;
        for c in 0..self.m {
            while k < self.pairs.len() && self.pairs[k].0 == c {
                self.row_idx.push(self.pairs[k].1);
                k += 1;
            }
            self.col_ptr.push(self.row_idx.len());
        }
        if self.col_ptr != self.prev_col_ptr || self.row_idx != self.prev_row_idx {
            self.symbolic = None;
        }
    }

    pub fn value_len(&self) -> usize {
        self.row_idx.len()
    }

    /// Slot of entry (row, col); it must have been declared.
    pub fn slot(&self, row: usize, col: usize) -> usize {
        let (a, b) = (self.col_ptr[col], self.col_ptr[col + 1]);
        match self.row_idx[a..b].binary_search(&row) {
            Ok(k) => a + k,
            Err(_) => unreachable!("undeclared sparse entry ({row}, {col})"),
        }
    }

    /// Factors the matrix with values `values` (pattern order) and solves in place.
    pub fn solve(&mut self, values: &[f64], rhs: &mut [f64]) -> Result<(), Singular> {
        let m = self.m;
        if m == 0 {
            return Ok(());
        }
        let sym = SymbolicSparseColMatRef::new_checked(m, m, &self.col_ptr, None, &self.row_idx);
        if self.symbolic.is_none() {
            let s = factorize_symbolic_lu(sym, Default::default()).map_err(|_| Singular)?;
            let req = s
                .factorize_numeric_lu_scratch::<f64>(Par::Seq, Default::default())
                .or(s.solve_in_place_scratch::<f64>(1, Par::Seq));
            self.buf = Some(MemBuffer::try_new(req).map_err(|_| Singular)?);
            self.symbolic = Some(s);
            // A numeric factorisation of another size must not be reused (faer's
            // simplicial LU keeps its old dimensions otherwise).
            self.numeric = NumericLu::new();
        }
        let (Some(symbolic), Some(buf)) = (self.symbolic.as_ref(), self.buf.as_mut()) else {
            return Err(Singular);
        };
        let mat = SparseColMatRef::new(sym, values);
        let lu = symbolic
            .factorize_numeric_lu(
                &mut self.numeric,
                mat,
                Par::Seq,
                MemStack::new(buf),
                Default::default(),
            )
            .map_err(|_| Singular)?;
        let rhs_mat = MatMut::from_column_major_slice_mut(rhs, m, 1);
        lu.solve_in_place_with_conj(Conj::No, rhs_mat, Par::Seq, MemStack::new(buf));
        if rhs.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(Singular)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 3x3 system whose first pivot is zero (needs a row swap).
    #[test]
    #[allow(clippy::needless_range_loop)]
    fn dense_and_sparse_solve_small_system() {
        // Rows: 0*1+2*2+1*3 = 7, 1+2+3 = 6, 2*1+1*2+0 = 4 for x = (1, 2, 3).
        let a = [[0.0, 2.0, 1.0], [1.0, 1.0, 1.0], [2.0, 1.0, 0.0]];
        let b = [7.0, 6.0, 4.0];
        let mut d = DenseLu::default();
        d.set_size(3);
        let mut vals = vec![0.0; d.value_len()];
        for r in 0..3 {
            for c in 0..3 {
                vals[d.slot(r, c)] = a[r][c];
            }
        }
        let mut x = b;
        d.solve(&vals, &mut x).unwrap();
        for (xi, ei) in x.iter().zip([1.0, 2.0, 3.0]) {
            assert!((xi - ei).abs() < 1e-12);
        }

        let mut s = SparseLu::default();
        s.begin(3);
        for r in 0..3 {
            for c in 0..3 {
                if a[r][c] != 0.0 {
                    s.add_entry(r, c);
                }
            }
        }
        s.finish();
        let mut sv = vec![0.0; s.value_len()];
        for r in 0..3 {
            for c in 0..3 {
                if a[r][c] != 0.0 {
                    sv[s.slot(r, c)] = a[r][c];
                }
            }
        }
        let mut y = b;
        s.solve(&sv, &mut y).unwrap();
        for (yi, ei) in y.iter().zip([1.0, 2.0, 3.0]) {
            assert!((yi - ei).abs() < 1e-12, "{y:?}");
        }
        // Reuse of the cached symbolic factorisation with new values: 2*A x = b gives x/2.
        for v in &mut sv {
            *v *= 2.0;
        }
        let mut y = b;
        s.solve(&sv, &mut y).unwrap();
        for (yi, ei) in y.iter().zip([0.5, 1.0, 1.5]) {
            assert!((yi - ei).abs() < 1e-12, "{y:?}");
        }
    }

    #[test]
    fn dense_detects_singular() {
        let mut d = DenseLu::default();
        d.set_size(2);
        // [[1, 1], [1, 1]] is singular.
        let vals = [1.0, 1.0, 1.0, 1.0];
        let mut x = [1.0, 2.0];
        assert_eq!(d.solve(&vals, &mut x), Err(Singular));
    }
}
