//! A sum tree and a min tree over the same leaves, for proportional prioritized replay.
//!
//! Both are complete binary trees over `len` leaves rounded up to a power of two, stored in one
//! array each (node 1 is the root, node n has children 2n and 2n + 1, leaves start at `size`).
//! Every inner node is recomputed as exactly `left + right` (and `min(left, right)`) whenever a
//! leaf below it changes, so a tree rebuilt from its leaves is bitwise identical to one updated
//! leaf by leaf. A leaf of value 0 is inactive: it contributes nothing to the sum and +inf to
//! the minimum.

#[derive(Debug, Clone, PartialEq)]
pub struct PriorityTree {
    len: usize,
    size: usize,
    sum: Vec<f64>,
    min: Vec<f64>,
}

impl PriorityTree {
    /// `len` leaves, all 0.
    pub fn new(len: usize) -> Self {
        let size = len.max(1).next_power_of_two();
        PriorityTree {
            len,
            size,
            sum: vec![0.0; 2 * size],
            min: vec![f64::INFINITY; 2 * size],
        }
    }

    /// Builds a tree over `leaves` (each finite and >= 0).
    pub fn from_leaves(leaves: &[f64]) -> Self {
        let mut t = PriorityTree::new(leaves.len());
        for (i, &v) in leaves.iter().enumerate() {
            t.sum[t.size + i] = v;
            t.min[t.size + i] = leaf_min(v);
        }
        for n in (1..t.size).rev() {
            t.pull(n);
        }
        t
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Bytes held by both trees.
    pub fn bytes(&self) -> usize {
        (self.sum.len() + self.min.len()) * std::mem::size_of::<f64>()
    }

    pub fn get(&self, i: usize) -> f64 {
        self.sum[self.size + i]
    }

    pub fn leaves(&self) -> &[f64] {
        &self.sum[self.size..self.size + self.len]
    }

    /// Sets leaf `i` to `value` (finite, >= 0; 0 deactivates it).
    pub fn set(&mut self, i: usize, value: f64) {
        assert!(
            i < self.len,
            "tree leaf {i} out of range ({} leaves)",
            self.len
        );
        debug_assert!(value.is_finite() && value >= 0.0, "leaf value {value}");
        let mut n = self.size + i;
        self.sum[n] = value;
        self.min[n] = leaf_min(value);
        while n > 1 {
            n /= 2;
            self.pull(n);
        }
    }

    fn pull(&mut self, n: usize) {
        self.sum[n] = self.sum[2 * n] + self.sum[2 * n + 1];
        self.min[n] = self.min[2 * n].min(self.min[2 * n + 1]);
    }

    /// Sum of all leaves.
    pub fn total(&self) -> f64 {
        self.sum[1]
    }

    /// Smallest active leaf, +inf when none is active.
    pub fn min(&self) -> f64 {
        self.min[1]
    }

    /// Sum of leaves `0..i`, accumulated along the path to leaf `i`.
    pub fn prefix_sum(&self, i: usize) -> f64 {
        assert!(
            i <= self.len,
            "prefix end {i} out of range ({} leaves)",
            self.len
        );
        if i == self.size {
            return self.total();
        }
        let mut acc = 0.0;
        let mut n = self.size + i;
        while n > 1 {
            if n % 2 == 1 {
                acc += self.sum[n - 1];
            }
            n /= 2;
        }
        acc
    }

    /// The active leaf `i` with `prefix_sum(i) <= mass < prefix_sum(i + 1)` (the descent goes
    /// left whenever the right subtree is empty, so rounding never lands on an inactive leaf).
    /// `None` when no leaf is active.
    pub fn find(&self, mass: f64) -> Option<usize> {
        if self.total() <= 0.0 {
            return None;
        }
        let mut u = mass;
        let mut n = 1;
        while n < self.size {
            let left = self.sum[2 * n];
            if u < left || self.sum[2 * n + 1] <= 0.0 {
                n *= 2;
            } else {
                u -= left;
                n = 2 * n + 1;
            }
        }
        Some(n - self.size)
    }

    /// [`PriorityTree::find`] for many masses at once, descending all of them one level at a
    /// time so that their memory accesses overlap. `false` (and `out` empty) when no leaf is
    /// active.
    pub fn find_many(&self, masses: &[f64], out: &mut Vec<usize>) -> bool {
        out.clear();
        if self.total() <= 0.0 {
            return false;
        }
        let mut u = masses.to_vec();
        out.resize(masses.len(), 1);
        let mut width = 1;
        while width < self.size {
            for (n, u) in out.iter_mut().zip(&mut u) {
                let left = self.sum[2 * *n];
                if *u < left || self.sum[2 * *n + 1] <= 0.0 {
                    *n *= 2;
                } else {
                    *u -= left;
                    *n = 2 * *n + 1;
                }
            }
            width *= 2;
        }
        for n in out.iter_mut() {
            *n -= self.size;
        }
        true
    }
}

fn leaf_min(v: f64) -> f64 {
    if v > 0.0 {
        v
    } else {
        f64::INFINITY
    }
}
