//! The checks that keep ranks in step: one outcome for work each rank does alone, one
//! config, one set of parameters; and which rank computes which micro-batch.

use burn::module::{Module, ModuleVisitor, Param};
use burn::prelude::*;

use super::Collective;
use crate::run::config_differences;
use crate::{TrainConfig, TrainError};

/// Whether rank `rank` of `ranks` computes micro-batch `micro` of a step (round robin, so
/// the ranks' shares are disjoint and together cover the step).
pub fn owns(micro: usize, rank: usize, ranks: usize) -> bool {
    micro % ranks == rank
}

/// One outcome for something every rank does on its own (reading the config, loading the
/// data, restoring a checkpoint): `Ok` on every rank only if it succeeded on every rank;
/// otherwise every rank returns the same error, naming each failed rank and its message,
/// so no rank is left waiting for the others. One process keeps its own error as it is.
pub fn agree<T>(
    ranks: &dyn Collective,
    what: &str,
    result: Result<T, TrainError>,
) -> Result<T, TrainError> {
    if ranks.size() == 1 {
        return result;
    }
    let mine = result.as_ref().err().map(|e| format!("{e}")).unwrap_or_default();
    let failures: Vec<String> = ranks
        .all_gather_bytes(mine.as_bytes())
        .iter()
        .enumerate()
        .filter(|(_, m)| !m.is_empty())
        .map(|(rank, m)| format!("rank {rank}: {}", String::from_utf8_lossy(m)))
        .collect();
    if failures.is_empty() {
        return result;
    }
    Err(TrainError::Ranks {
        message: format!(
            "{what} failed on {} of {} ranks; {}",
            failures.len(),
            ranks.size(),
            failures.join("; ")
        ),
    })
}

/// Refuses a run whose ranks resolved different configs (another file, another version,
/// another `--out`): the error names each differing rank and key, with rank 0's value and
/// that rank's.
pub fn check_same_config(ranks: &dyn Collective, config: &TrainConfig) -> Result<(), TrainError> {
    if ranks.size() == 1 {
        return Ok(());
    }
    let all = ranks.all_gather_bytes(config.to_toml()?.as_bytes());
    let root = String::from_utf8_lossy(&all[0]).into_owned();
    let mut problems = Vec::new();
    for (rank, text) in all.iter().enumerate().skip(1) {
        match config_differences(&root, &String::from_utf8_lossy(text), false) {
            Some(keys) => problems.extend(
                keys.into_iter()
                    .map(|(key, a, b)| format!("rank {rank} has {key} = {b}, rank 0 has {a}")),
            ),
            None => problems.push(format!("rank {rank}'s resolved config is not readable TOML")),
        }
    }
    if problems.is_empty() {
        return Ok(());
    }
    Err(TrainError::Ranks {
        message: format!(
            "the ranks' configs differ: {}; start every rank with the same config file and flags",
            problems.join("; ")
        ),
    })
}

/// A checksum of every parameter's bits, in module order (CRC-32 of the f32 values).
pub fn parameter_checksum<M: Module>(model: &M) -> u32 {
    struct Checksum(crc32fast::Hasher);
    impl ModuleVisitor for Checksum {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let data = param.val().into_data().convert::<f32>();
            match data.as_slice::<f32>() {
                Ok(values) => values.iter().for_each(|v| self.0.update(&v.to_le_bytes())),
                Err(_) => self.0.update(b"unreadable"),
            }
        }
    }
    let mut c = Checksum(crc32fast::Hasher::new());
    model.visit(&mut c);
    c.0.finalize()
}

/// Refuses to go on when the ranks' parameters differ after `steps_done` steps: they
/// apply identical updates, so a difference means a rank computed something else (other
/// data, a broken node, a bug). Every rank returns the same error.
pub fn check_parameters<M: Module>(
    ranks: &dyn Collective,
    model: &M,
    steps_done: usize,
) -> Result<(), TrainError> {
    if ranks.size() == 1 {
        return Ok(());
    }
    let sums: Vec<u32> = ranks
        .all_gather_bytes(&parameter_checksum(model).to_le_bytes())
        .iter()
        .map(|b| b.get(..4).and_then(|b| b.try_into().ok()).map_or(0, u32::from_le_bytes))
        .collect();
    let differing: Vec<String> = sums
        .iter()
        .enumerate()
        .filter(|(_, s)| **s != sums[0])
        .map(|(rank, s)| format!("rank {rank} has {s:08x}"))
        .collect();
    if differing.is_empty() {
        return Ok(());
    }
    Err(TrainError::Ranks {
        message: format!(
            "the ranks' parameters diverged by step {steps_done}: checksum {:08x} on rank 0, {}; \
             the run stopped before writing another checkpoint, so `--resume` continues from the last one",
            sums[0],
            differing.join(", ")
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A group of `size` ranks seen from `rank`, whose gathers return scripted payloads.
    struct Scripted {
        rank: usize,
        gathered: Vec<Vec<u8>>,
    }

    impl Collective for Scripted {
        fn rank(&self) -> usize {
            self.rank
        }
        fn size(&self) -> usize {
            self.gathered.len()
        }
        fn sum_f32(&self, _: &mut [f32]) {}
        fn sum_f64(&self, _: &mut [f64]) {}
        fn all_gather_bytes(&self, mine: &[u8]) -> Vec<Vec<u8>> {
            let mut out = self.gathered.clone();
            out[self.rank] = mine.to_vec();
            out
        }
    }

    #[test]
    fn shares_are_disjoint_and_cover_the_step() {
        for ranks in 1..=5 {
            for micro_batches in [ranks, 2 * ranks, 3 * ranks] {
                let mut seen = vec![0; micro_batches];
                for rank in 0..ranks {
                    let share: Vec<usize> =
                        (0..micro_batches).filter(|&j| owns(j, rank, ranks)).collect();
                    assert_eq!(share.len(), micro_batches / ranks, "equal shares");
                    share.iter().for_each(|&j| seen[j] += 1);
                }
                assert!(seen.iter().all(|&n| n == 1), "{ranks} ranks, {micro_batches}: {seen:?}");
            }
        }
    }

    #[test]
    fn a_failure_on_another_rank_fails_every_rank_and_names_it() {
        let ranks = Scripted { rank: 0, gathered: vec![vec![], b"data/x.obj: not found".to_vec()] };
        let err =
            agree(&ranks, "loading the data", Ok::<_, TrainError>(3)).unwrap_err().to_string();
        assert!(err.contains("rank 1: data/x.obj: not found"), "{err}");
        assert!(err.contains("loading the data failed on 1 of 2 ranks"), "{err}");
        let fine = Scripted { rank: 1, gathered: vec![vec![], vec![]] };
        assert_eq!(agree(&fine, "loading the data", Ok::<_, TrainError>(3)).unwrap(), 3);
    }

    #[test]
    fn a_differing_config_is_named_by_rank_and_key() {
        // A pre-training run with just its config resolves `model.encoder_run`.
        let encoder = physskin_testkit::temp_dir("ranks-encoder");
        let pre = crate::PretrainConfig::from_toml("", std::path::Path::new("p.toml")).unwrap();
        std::fs::write(encoder.join("config.toml"), toml::to_string(&pre).unwrap()).unwrap();
        let text = format!("[model]\nencoder_run = {:?}\n", encoder.display().to_string());
        let config = TrainConfig::from_toml(&text, std::path::Path::new("ranks.toml")).unwrap();
        let mut other = config.clone();
        other.train.lr = 0.125;
        let ranks =
            Scripted { rank: 0, gathered: vec![vec![], other.to_toml().unwrap().into_bytes()] };
        let err = check_same_config(&ranks, &config).unwrap_err().to_string();
        assert!(err.contains("rank 1 has train.lr = 0.125, rank 0 has 0.0005"), "{err}");
        let same =
            Scripted { rank: 0, gathered: vec![vec![], config.to_toml().unwrap().into_bytes()] };
        check_same_config(&same, &config).unwrap();
    }

    #[test]
    fn a_perturbed_rank_is_caught_by_the_checksum() {
        let device = physskin_testkit::test_device();
        let model = burn::nn::LinearConfig::new(3, 2).init(&device);
        let sum = parameter_checksum(&model);
        let agreeing = Scripted { rank: 0, gathered: vec![vec![], sum.to_le_bytes().to_vec()] };
        check_parameters(&agreeing, &model, 7).unwrap();
        let off = Scripted { rank: 0, gathered: vec![vec![], (sum ^ 1).to_le_bytes().to_vec()] };
        let err = check_parameters(&off, &model, 7).unwrap_err().to_string();
        assert!(err.contains("diverged by step 7") && err.contains("rank 1 has"), "{err}");
    }
}
