//! Memory is part of correctness (DESIGN.md §4, "Captures"): a build estimates its peak before it
//! allocates, and one that would not fit the memory available (or the model's `memory_limit`)
//! is refused with what it needs and which setting lowers it — never killed by the kernel.

use crate::error::{Error, Result};

/// Bytes the system can still give this process: `MemAvailable` of /proc/meminfo, lowered to
/// what a cgroup limit leaves; `None` where neither can be read (not Linux).
pub fn available() -> Option<u64> {
    let meminfo = std::fs::read_to_string("/proc/meminfo").ok();
    let avail = meminfo.as_deref().and_then(|m| field_kib(m, "MemAvailable:")).map(|k| k * 1024);
    let cgroup = cgroup_headroom();
    match (avail, cgroup) {
        (Some(a), Some(c)) => Some(a.min(c)),
        (a, c) => a.or(c),
    }
}

/// This process's resident set (`VmRSS`), if it can be read.
pub fn resident() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    field_kib(&status, "VmRSS:").map(|k| k * 1024)
}

/// A "Name:   1234 kB" field of a /proc file, in KiB.
fn field_kib(text: &str, name: &str) -> Option<u64> {
    let line = text.lines().find(|l| l.starts_with(name))?;
    line[name.len()..].split_whitespace().next()?.parse().ok()
}

/// What the cgroup (v2) memory limit leaves: memory.max − memory.current; `None` without one.
fn cgroup_headroom() -> Option<u64> {
    let read = |f: &str| std::fs::read_to_string(format!("/sys/fs/cgroup/{f}")).ok();
    let max: u64 = read("memory.max")?.trim().parse().ok()?; // "max" (no limit) does not parse
    let current: u64 = read("memory.current")?.trim().parse().ok()?;
    Some(max.saturating_sub(current))
}

/// Bytes as "1.2 GiB".
pub fn human(bytes: u64) -> String {
    let b = bytes as f64;
    if b >= (1u64 << 30) as f64 {
        format!("{:.1} GiB", b / (1u64 << 30) as f64)
    } else if b >= (1u64 << 20) as f64 {
        format!("{:.0} MiB", b / (1u64 << 20) as f64)
    } else {
        format!("{:.0} KiB", b / 1024.0)
    }
}

/// An estimate of the memory something will hold at its peak, item by item.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Estimate {
    /// (what, bytes), largest first once [`Estimate::sorted`].
    pub items: Vec<(String, u64)>,
}

impl Estimate {
    pub fn add(&mut self, what: impl Into<String>, bytes: u64) {
        if bytes > 0 {
            self.items.push((what.into(), bytes));
        }
    }
    pub fn total(&self) -> u64 {
        self.items.iter().map(|i| i.1).sum()
    }
    fn sorted(&self) -> Vec<(String, u64)> {
        let mut v = self.items.clone();
        v.sort_by_key(|i| std::cmp::Reverse(i.1));
        v
    }

    /// Refuses when the estimate exceeds `limit` (the model's memory_limit) or, of it, the part
    /// not yet allocated (`new` bytes) exceeds what the system has available. `lower` says which
    /// settings lower it.
    pub fn check(&self, what: &str, new: u64, limit: Option<u64>, lower: &str) -> Result<()> {
        let total = self.total();
        let items =
            self.sorted().iter().take(4).map(|(w, b)| format!("{w} {}", human(*b))).collect::<Vec<_>>().join(", ");
        if let Some(limit) = limit {
            if total > limit {
                return Err(Error::Memory(format!(
                    "{what} needs about {} ({items}), more than memory_limit = {}; {lower}",
                    human(total),
                    human(limit)
                )));
            }
        }
        if let Some(avail) = available() {
            // Keep a tenth of what is free for everything else.
            if new > avail / 10 * 9 {
                return Err(Error::Memory(format!(
                    "{what} needs about {} more ({items}), but only {} of memory is available; {lower}",
                    human(new),
                    human(avail)
                )));
            }
        }
        Ok(())
    }
}

/// Refuses, before anything is allocated, a new allocation of `items` (what, bytes) that the
/// memory available would not hold: a size from a file or an argument that claims gigabytes is
/// an error, not an abort. `lower` says what lowers it.
pub fn check_new(what: &str, items: &[(&str, u64)], lower: &str) -> Result<()> {
    let mut e = Estimate::default();
    for &(w, b) in items {
        e.add(w, b);
    }
    e.check(what, e.total(), None, lower)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn estimates_refuse_what_does_not_fit_and_say_why() {
        let mut e = Estimate::default();
        e.add("pyramid", 3 << 30);
        e.add("views", 1 << 20);
        e.add("nothing", 0);
        assert_eq!(e.items.len(), 2);
        assert_eq!(e.total(), (3 << 30) + (1 << 20));
        let m = e.check("the build", 0, Some(1 << 30), "use fewer layers").unwrap_err().to_string();
        assert!(m.contains("needs about 3.0 GiB") && m.contains("memory_limit = 1.0 GiB"), "{m}");
        assert!(m.contains("pyramid 3.0 GiB, views 1 MiB") && m.ends_with("use fewer layers"), "{m}");
        assert!(e.check("the build", 0, Some(4 << 30), "x").is_ok());
        if let Some(a) = available() {
            assert!(a > 0 && resident().is_some());
            let m = e.check("the build", a, None, "x").unwrap_err().to_string();
            assert!(m.contains("of memory is available"), "{m}");
        }
        assert_eq!(field_kib("MemTotal:  10 kB\nMemAvailable:   2048 kB\n", "MemAvailable:"), Some(2048));
    }
}
