//! A frame rendered on a real (one-node) Slurm cluster as a 4-task job array plus a dependent
//! merge job equals the single-process render byte for byte, also after one task is killed and
//! requeued: `scripts/slurm/cluster-test.sh`, which starts and stops the cluster
//! (`scripts/slurm/local-cluster.sh`). Skipped, with a message, where Slurm is not installed
//! (`apt-get install -y --no-install-recommends slurmctld slurmd slurm-client munge`; `.ci/run`
//! installs it) or the test does not run as root.

use std::path::Path;
use std::process::Command;

fn installed(cmd: &str) -> bool {
    Command::new("sh")
        .args(["-c", &format!("command -v {cmd}")])
        .output()
        .is_ok_and(|o| o.status.success())
}

#[test]
fn a_slurm_job_array_merges_into_the_single_process_frame() {
    let missing: Vec<&str> = ["slurmctld", "slurmd", "sbatch", "munged"]
        .into_iter()
        .filter(|c| !installed(c))
        .collect();
    if !missing.is_empty() {
        eprintln!(
            "SKIPPED a_slurm_job_array_merges_into_the_single_process_frame: {} not installed \
             (apt-get install -y --no-install-recommends slurmctld slurmd slurm-client munge)",
            missing.join(", ")
        );
        return;
    }
    let uid = Command::new("id").arg("-u").output().unwrap();
    if String::from_utf8_lossy(&uid.stdout).trim() != "0" {
        eprintln!(
            "SKIPPED a_slurm_job_array_merges_into_the_single_process_frame: the one-node \
             cluster needs root"
        );
        return;
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/slurm/cluster-test.sh");
    let out = Command::new(&script)
        .env("MANYLIGHTS", env!("CARGO_BIN_EXE_manylights"))
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("{text}");
    assert!(out.status.success(), "cluster-test.sh failed:\n{text}");
    for line in [
        "run 1: merged frame == single-process render, byte for byte",
        "merge job",
        "run 2: requeued task, merged frame == single-process render, byte for byte",
        "cluster-test: passed",
    ] {
        assert!(text.contains(line), "'{line}' missing from:\n{text}");
    }
}
