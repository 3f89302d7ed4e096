//! Thread counts for the per-frame work: an explicit argument, else `VDTEX_NUM_THREADS`, else
//! rayon's global pool (all cores, or `RAYON_NUM_THREADS`). Pools are made once per size.

use crate::error::{Error, Result};
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

static POOLS: OnceLock<Mutex<HashMap<usize, Arc<rayon::ThreadPool>>>> = OnceLock::new();

/// The thread count asked for: `threads`, else `VDTEX_NUM_THREADS`; `None` means rayon's default.
pub fn requested(threads: Option<usize>) -> Result<Option<usize>> {
    let n = match threads {
        Some(n) => Some(n),
        None => match std::env::var("VDTEX_NUM_THREADS") {
            Ok(s) if !s.trim().is_empty() => Some(
                s.trim()
                    .parse::<usize>()
                    .map_err(|_| Error::Value(format!("VDTEX_NUM_THREADS must be a positive integer, got {s:?}")))?,
            ),
            _ => None,
        },
    };
    if n == Some(0) {
        return Err(Error::Value("the thread count must be at least 1, got 0".into()));
    }
    Ok(n)
}

/// Runs `f` on a pool of the requested size (see [`requested`]).
pub fn install<R: Send>(threads: Option<usize>, f: impl FnOnce() -> R + Send) -> Result<R> {
    let Some(n) = requested(threads)? else { return Ok(f()) };
    let pool = {
        let pools = POOLS.get_or_init(|| Mutex::new(HashMap::new()));
        let mut pools = pools.lock().map_err(|_| Error::Value("thread pool cache lock poisoned".into()))?;
        match pools.get(&n) {
            Some(p) => p.clone(),
            None => {
                let p = Arc::new(
                    rayon::ThreadPoolBuilder::new()
                        .num_threads(n)
                        .thread_name(|i| format!("vdtex-{i}"))
                        .build()
                        .map_err(|e| Error::Value(format!("could not start {n} threads: {e}")))?,
                );
                pools.insert(n, p.clone());
                p
            }
        }
    };
    Ok(pool.install(f))
}
