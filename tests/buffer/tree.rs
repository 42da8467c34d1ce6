//! The sum/min tree against brute force, over many random update sequences.

use panda_rl::buffer::PriorityTree;
use panda_rl::rng;
use rand::Rng as _;

fn brute_prefix(leaves: &[f64]) -> Vec<f64> {
    let mut p = vec![0.0];
    for &v in leaves {
        p.push(p.last().unwrap() + v);
    }
    p
}

fn brute_min(leaves: &[f64]) -> f64 {
    leaves
        .iter()
        .copied()
        .filter(|&v| v > 0.0)
        .fold(f64::INFINITY, f64::min)
}

/// Values on a 2^-10 grid below 2^10: every partial sum of up to 2^20 of them is exact in f64
/// in any order, so tree and brute force must agree bit for bit.
#[test]
fn dyadic_updates_match_brute_force_exactly() {
    let mut r = rng::stream(1, "tree-test", 0);
    for seq in 0..300 {
        let len = r.gen_range(1..=70usize);
        let mut tree = PriorityTree::new(len);
        let mut leaves = vec![0.0; len];
        for _ in 0..r.gen_range(1..200) {
            let i = r.gen_range(0..len);
            let v = if r.gen_bool(0.2) {
                0.0
            } else {
                f64::from(r.gen_range(1u32..1 << 20)) / 1024.0
            };
            tree.set(i, v);
            leaves[i] = v;
            let prefix = brute_prefix(&leaves);
            assert_eq!(tree.total(), prefix[len], "sequence {seq}");
            assert_eq!(tree.min(), brute_min(&leaves), "sequence {seq}");
            for (k, &p) in prefix.iter().enumerate() {
                assert_eq!(tree.prefix_sum(k), p, "sequence {seq}, prefix {k}");
            }
            assert_eq!(tree.leaves(), &leaves[..]);
        }
        // find: the leaf whose interval holds the mass, never an inactive one.
        let prefix = brute_prefix(&leaves);
        if tree.total() > 0.0 {
            for _ in 0..50 {
                let u = r.gen::<f64>() * tree.total();
                let i = tree.find(u).unwrap();
                assert!(leaves[i] > 0.0);
                assert!(
                    prefix[i] <= u && u < prefix[i + 1],
                    "sequence {seq}: u {u} -> {i}"
                );
            }
            // At and beyond the total the last active leaf is returned.
            let last = leaves.iter().rposition(|&v| v > 0.0).unwrap();
            assert_eq!(tree.find(tree.total()), Some(last));
            assert_eq!(tree.find(tree.total() * 2.0), Some(last));
        } else {
            assert_eq!(tree.find(0.0), None);
            let mut many = vec![7];
            assert!(!tree.find_many(&[0.0], &mut many) && many.is_empty());
        }
        // Rebuilding from the leaves reproduces every inner node.
        assert!(PriorityTree::from_leaves(&leaves) == tree, "sequence {seq}");
    }
}

/// Arbitrary positive floats: sums agree with brute force to rounding, the minimum exactly.
#[test]
fn arbitrary_updates_match_brute_force_to_rounding() {
    let mut r = rng::stream(2, "tree-test", 0);
    for seq in 0..200 {
        let len = r.gen_range(1..=300usize);
        let mut tree = PriorityTree::new(len);
        let mut leaves = vec![0.0; len];
        for _ in 0..r.gen_range(1..500) {
            let i = r.gen_range(0..len);
            let v = if r.gen_bool(0.1) {
                0.0
            } else {
                r.gen::<f64>().powi(3) * 10f64.powi(r.gen_range(-3..4))
            };
            tree.set(i, v);
            leaves[i] = v;
        }
        let prefix = brute_prefix(&leaves);
        let tol = 1e-12 * prefix[len].max(f64::MIN_POSITIVE);
        assert!((tree.total() - prefix[len]).abs() <= tol, "sequence {seq}");
        for (k, &p) in prefix.iter().enumerate() {
            assert!(
                (tree.prefix_sum(k) - p).abs() <= tol,
                "sequence {seq}, prefix {k}"
            );
        }
        assert_eq!(tree.min(), brute_min(&leaves), "sequence {seq}");
        assert!(PriorityTree::from_leaves(&leaves) == tree, "sequence {seq}");
    }
}
