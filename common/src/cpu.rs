//! CPU time: this process and its children (`getrusage`), and the whole machine
//! (`/proc/stat`), so a timed run can say how much of the machine other processes took.

use serde::{Deserialize, Serialize};
use std::time::Instant;

/// The machine's cores (what `available_parallelism` reports; 1 when it cannot tell).
pub fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// CPU seconds of this process plus its reaped children, user and system.
pub fn own_and_children_cpu_s() -> f64 {
    let secs = |who| {
        // SAFETY: getrusage fills the struct we pass.
        let mut u: libc::rusage = unsafe { std::mem::zeroed() };
        unsafe { libc::getrusage(who, &mut u) };
        let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
        tv(u.ru_utime) + tv(u.ru_stime)
    };
    secs(libc::RUSAGE_SELF) + secs(libc::RUSAGE_CHILDREN)
}

/// Busy CPU seconds of the whole machine since boot (every state of the `cpu` line of
/// `/proc/stat` but idle and iowait), or `None` where it cannot be read.
pub fn machine_busy_s() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/stat").ok()?;
    let line = text.lines().find(|l| l.starts_with("cpu "))?;
    let ticks: Vec<f64> = line
        .split_whitespace()
        .skip(1)
        .map(|x| x.parse::<f64>().ok())
        .collect::<Option<_>>()?;
    // user nice system idle iowait irq softirq steal (guest time is inside user).
    let busy: f64 = ticks
        .iter()
        .take(8)
        .enumerate()
        .filter(|(i, _)| *i != 3 && *i != 4)
        .map(|(_, t)| t)
        .sum();
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    (hz > 0).then(|| busy / hz as f64)
}

/// A stopwatch over wall time, our CPU time and the machine's.
pub struct CpuClock {
    wall: Instant,
    own: f64,
    machine: Option<f64>,
}

/// What a [`CpuClock`] measured.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CpuUse {
    pub wall_s: f64,
    /// This process and the children it reaped meanwhile.
    pub own_cpu_s: f64,
    /// Every other process of the machine (`None` without `/proc/stat`).
    pub others_cpu_s: Option<f64>,
    /// `others_cpu_s` as a share of the machine's capacity over the wall time.
    pub others_share: Option<f64>,
}

/// CPU seconds, user and system, of the live process `pid` and of its live children (a
/// learner and its actors), each with the children it reaped; `None` when `pid` is gone.
/// This is what a start had used before it finished, which `getrusage` cannot tell.
pub fn tree_cpu_s(pid: u32) -> Option<f64> {
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    if hz <= 0 {
        return None;
    }
    // Fields after the command's closing parenthesis: state is 3, ppid 4, utime 14 … cstime 17.
    let stat = |p: &str| -> Option<(u32, f64)> {
        let text = std::fs::read_to_string(format!("/proc/{p}/stat")).ok()?;
        let rest = text.get(text.rfind(')')? + 2..)?;
        let f: Vec<&str> = rest.split_whitespace().collect();
        let ppid = f.get(1)?.parse().ok()?;
        let ticks: f64 = f
            .get(11..15)?
            .iter()
            .filter_map(|x| x.parse::<f64>().ok())
            .sum();
        Some((ppid, ticks / hz as f64))
    };
    let (_, own) = stat(&pid.to_string())?;
    let children: f64 = std::fs::read_dir("/proc")
        .ok()?
        .filter_map(|e| e.ok())
        .filter_map(|e| e.file_name().into_string().ok())
        .filter(|n| n.bytes().all(|b| b.is_ascii_digit()))
        .filter_map(|n| stat(&n))
        .filter(|(ppid, _)| *ppid == pid)
        .map(|(_, s)| s)
        .sum();
    Some(own + children)
}

impl CpuClock {
    pub fn start() -> Self {
        CpuClock {
            wall: Instant::now(),
            own: own_and_children_cpu_s(),
            machine: machine_busy_s(),
        }
    }

    pub fn stop(&self) -> CpuUse {
        self.sample(0.0)
    }

    /// What the clock has measured so far, counting `live_cpu_s` more of our own CPU: that of
    /// children still running ([`tree_cpu_s`]), which `getrusage` counts only once reaped.
    pub fn sample(&self, live_cpu_s: f64) -> CpuUse {
        let wall_s = self.wall.elapsed().as_secs_f64();
        let own_cpu_s = own_and_children_cpu_s() - self.own + live_cpu_s;
        let cores = cores() as f64;
        let others_cpu_s = match (self.machine, machine_busy_s()) {
            (Some(a), Some(b)) => Some((b - a - own_cpu_s).max(0.0)),
            _ => None,
        };
        CpuUse {
            wall_s,
            own_cpu_s,
            others_cpu_s,
            others_share: others_cpu_s.map(|o| o / (wall_s * cores).max(1e-9)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_live_child_tree_is_measured_and_a_gone_one_is_none() {
        let mut child = std::process::Command::new("sh")
            .args([
                "-c",
                "i=0; while [ $i -lt 200000 ]; do i=$((i+1)); done; sleep 30",
            ])
            .spawn()
            .expect("sh");
        let pid = child.id();
        let t = Instant::now();
        let mut used = 0.0;
        while used < 0.05 && t.elapsed().as_secs() < 20 {
            used = tree_cpu_s(pid).expect("alive");
            std::thread::yield_now();
        }
        assert!(used >= 0.05, "the busy child used {used} s");
        child.kill().expect("kill");
        child.wait().expect("reaped");
        assert_eq!(tree_cpu_s(pid), None);
    }

    #[test]
    fn own_work_is_not_counted_as_others() {
        let clock = CpuClock::start();
        let t = Instant::now();
        let mut x = 0u64;
        while t.elapsed().as_millis() < 300 {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
        }
        let u = clock.stop();
        assert!(u.own_cpu_s > 0.2 && u.own_cpu_s < 1.0, "{u:?}");
        // Others can at most fill the rest of the machine (ticks read in the wrong unit fail).
        let cores = cores() as f64;
        if let Some(o) = u.others_cpu_s {
            assert!((0.0..=cores * u.wall_s + 0.05).contains(&o), "{u:?}");
        }
    }
}
