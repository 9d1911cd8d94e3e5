//! Input blocking round trips (proptest).

use proptest::prelude::*;

use super::Blocking;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    // expand then compress is the identity on block values (each block's first step carries
    // its value), and compress then expand is the identity on block-constant step sequences;
    // every step lies in exactly one block and a block's steps are contiguous.
    #[test]
    fn expand_compress_round_trip(
        n_steps in 1usize..100,
        block in 1usize..20,
        seed_vals in proptest::collection::vec(60.0f64..90.0, 100),
    ) {
        let block_steps = block.min(n_steps);
        let b = Blocking { n_steps, block_steps };
        let nb = b.n_blocks();
        prop_assert!(nb * block_steps >= n_steps && (nb - 1) * block_steps < n_steps);
        let blocks: Vec<f64> = seed_vals[..nb].to_vec();
        let mut steps = vec![0.0; n_steps];
        b.expand(&blocks, &mut steps);
        let mut back = vec![0.0; nb];
        b.compress(&steps, &mut back);
        prop_assert_eq!(&back, &blocks);
        let mut again = vec![0.0; n_steps];
        b.expand(&back, &mut again);
        prop_assert_eq!(&again, &steps);
        for k in 0..n_steps {
            let j = b.block_of(k);
            prop_assert!(b.first_step(j) <= k && k < b.first_step(j) + block_steps);
            prop_assert_eq!(steps[k], blocks[j]);
        }
    }
}
