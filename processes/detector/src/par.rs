//! Data parallelism that cannot change a result: items split into
//! contiguous chunks, one per thread, each item computed on its own, and
//! the results returned in the items' order (issue 35: the detector uses
//! both cores of a two-core computer, and a lockstep run stays
//! byte-identical with any thread count).

/// `f(i, &items[i])` for every item, in order, on up to `threads` threads
/// (the caller's among them). With one thread, or one item, nothing is
/// spawned.
pub fn map_in_order<T, R, F>(threads: usize, items: &[T], f: F) -> Vec<R>
where
    T: Sync,
    R: Send,
    F: Fn(usize, &T) -> R + Sync,
{
    let threads = threads.clamp(1, items.len().max(1));
    if threads == 1 {
        return items.iter().enumerate().map(|(i, x)| f(i, x)).collect();
    }
    let chunk = items.len().div_ceil(threads);
    let f = &f;
    std::thread::scope(|s| {
        let mut parts = items.chunks(chunk).enumerate();
        let first = parts.next();
        let handles: Vec<_> = parts
            .map(|(c, part)| {
                s.spawn(move || {
                    part.iter()
                        .enumerate()
                        .map(|(k, x)| f(c * chunk + k, x))
                        .collect::<Vec<R>>()
                })
            })
            .collect();
        let mut out: Vec<R> = first
            .map(|(_, part)| part.iter().enumerate().map(|(k, x)| f(k, x)).collect())
            .unwrap_or_default();
        for h in handles {
            match h.join() {
                Ok(v) => out.extend(v),
                // A panic in a worker is a panic of the caller's.
                Err(p) => std::panic::resume_unwind(p),
            }
        }
        out
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn any_thread_count_gives_the_same_ordered_result() {
        let items: Vec<u64> = (0..13).collect();
        let one = map_in_order(1, &items, |i, x| (i as u64) * 1000 + x * x);
        for t in [2, 3, 4, 16] {
            assert_eq!(
                map_in_order(t, &items, |i, x| (i as u64) * 1000 + x * x),
                one
            );
        }
        assert!(map_in_order(4, &[] as &[u64], |_, x| *x).is_empty());
    }
}
