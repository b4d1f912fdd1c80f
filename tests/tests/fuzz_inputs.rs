//! Bounded fuzzing of every text and binary file physskin reads besides meshes (those are in
//! `crates/geom/tests/fuzz_readers.rs`): scene TOML, training and pre-training config TOML,
//! exported model files and training checkpoints. ≥ 10,000 mutated inputs of each kind: zero panics, and every
//! error names the file it came from.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use physskin_runtime::{LoadedModel, Scene};
use physskin_tests::{quick_model, temp_dir, test_device};
use physskin_train::{PretrainConfig, TrainConfig};

/// A small deterministic generator (xorshift64*).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

const TOKENS: [&str; 14] = [
    "nan", "inf", "-1", "0", "1e308", "-1e308", "\"\"", "[]", "{}", "true", "=", "[[", "]]",
    "\"x\"",
];

/// One mutation of a TOML text: a byte flip, a cut, a duplicated or deleted line, or a
/// value replaced by an extreme token.
fn mutate_text(text: &str, rng: &mut Rng) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    for _ in 0..1 + rng.below(3) {
        if lines.is_empty() {
            break;
        }
        let i = rng.below(lines.len());
        match rng.below(6) {
            0 => {
                let mut b = lines[i].clone().into_bytes();
                if !b.is_empty() {
                    let k = rng.below(b.len());
                    b[k] = (rng.next() & 0x7f) as u8;
                }
                lines[i] = String::from_utf8_lossy(&b).into_owned();
            }
            1 => lines.truncate(i),
            2 => {
                let l = lines[i].clone();
                lines.insert(i, l);
            }
            3 => {
                lines.remove(i);
            }
            _ => {
                if let Some(eq) = lines[i].find('=') {
                    let t = TOKENS[rng.below(TOKENS.len())];
                    lines[i] = format!("{}= {t}", &lines[i][..eq]);
                }
            }
        }
    }
    lines.join("\n")
}

fn seeds(dir: &str) -> Vec<String> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(dir);
    let mut v: Vec<String> = std::fs::read_dir(&root)
        .unwrap()
        .filter_map(|e| {
            let p = e.ok()?.path();
            (p.extension()? == "toml").then(|| std::fs::read_to_string(&p).ok()).flatten()
        })
        .collect();
    v.sort();
    assert!(!v.is_empty(), "no seeds in {}", root.display());
    v
}

/// Runs `parse` on `count` mutants of `seeds`; fails on a panic or on an error that does
/// not name `name`.
fn fuzz_texts(
    seeds: &[String],
    count: usize,
    name: &str,
    parse: impl Fn(&str) -> Result<(), String>,
) {
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let mut errors = 0;
    for k in 0..count {
        let text = mutate_text(&seeds[k % seeds.len()], &mut rng);
        match catch_unwind(AssertUnwindSafe(|| parse(&text))) {
            Err(_) => panic!("{name}: panic on input {k}:\n{text}"),
            Ok(Err(e)) => {
                assert!(e.contains(name), "{name}: error does not name the file: {e}");
                errors += 1;
            }
            Ok(Ok(())) => {}
        }
    }
    assert!(errors > count / 10, "{name}: only {errors} of {count} mutants refused");
}

#[test]
fn mutated_scene_and_config_files_never_panic_and_name_the_file() {
    let t0 = std::time::Instant::now();
    let scenes = seeds("configs/scenes");
    fuzz_texts(&scenes, 10_000, "fuzz_scene.toml", |text| {
        Scene::from_toml(text, Path::new("fuzz_scene.toml")).map(|_| ()).map_err(|e| e.to_string())
    });
    let configs = seeds("configs");
    fuzz_texts(&configs, 10_000, "fuzz_train.toml", |text| {
        TrainConfig::from_toml(text, Path::new("fuzz_train.toml"))
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
    fuzz_texts(&configs, 10_000, "fuzz_pretrain.toml", |text| {
        PretrainConfig::from_toml(text, Path::new("fuzz_pretrain.toml"))
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
    assert!(t0.elapsed().as_secs() < 60, "fuzzing took {:?}", t0.elapsed());
}

#[test]
fn mutated_model_files_never_panic_and_name_the_file() {
    let dir = temp_dir("fuzz-model");
    let device = test_device();
    let model = quick_model(&dir, &device);
    let bytes = std::fs::read(&model).unwrap();
    let mut rng = Rng(0x1234_5678_9abc_def1);
    let t0 = std::time::Instant::now();
    for k in 0..10_000 {
        let mut b = bytes.clone();
        match rng.below(4) {
            0 => b.truncate(rng.below(b.len())),
            1 => {
                for _ in 0..1 + rng.below(8) {
                    let i = rng.below(b.len());
                    b[i] ^= 1 << rng.below(8);
                }
            }
            2 => {
                // Mutate the JSON header, then re-seal the checksum so the parser has to
                // judge the contents (sizes, architecture, conventions) itself.
                let i = 20 + rng.below(400.min(b.len() - 24));
                b[i] = b"0123456789{}[]\",:-e "[rng.below(20)];
                let body = b.len() - 4;
                let crc = crc32fast_hash(&b[..body]);
                b[body..].copy_from_slice(&crc.to_le_bytes());
            }
            _ => {
                let i = rng.below(b.len());
                b.splice(i..i, (0..rng.below(64)).map(|_| rng.next() as u8));
            }
        }
        let r = catch_unwind(AssertUnwindSafe(|| physskin_model::decode_export(&b).map(|_| ())));
        assert!(r.is_ok(), "decode_export panicked on mutant {k}");
        // Every 50th mutant goes through the runtime loader: the error must name the file.
        if k % 50 == 0 {
            let p = dir.join(format!("mutant_{k}.psk"));
            std::fs::write(&p, &b).unwrap();
            let r = catch_unwind(AssertUnwindSafe(|| LoadedModel::load(&p, &device).map(|_| ())));
            match r {
                Err(_) => panic!("LoadedModel::load panicked on mutant {k}"),
                Ok(Err(e)) => {
                    let msg = e.to_string();
                    assert!(msg.contains(&format!("mutant_{k}.psk")), "{msg}");
                }
                Ok(Ok(())) => {}
            }
        }
    }
    assert!(t0.elapsed().as_secs() < 60, "fuzzing took {:?}", t0.elapsed());
}

#[test]
fn mutated_training_checkpoints_never_panic_and_name_the_file() {
    let dir = temp_dir("fuzz-ckpt");
    let device = test_device();
    quick_model(&dir, &device);
    let run = dir.join("quick");
    let config = TrainConfig::from_run(&run).unwrap();
    let (step, original) = physskin_train::latest_checkpoint(&run).unwrap();
    let read = |f: &str| std::fs::read(original.join(f)).unwrap();
    let (model, optim, state) = (read("model.bpk"), read("optimizer.bin"), read("state.toml"));
    let state = String::from_utf8(state).unwrap();
    // The training split of quick_model: 3 shapes, 1 held out.
    assert_eq!(physskin_train::check_resumable(&config, &original, 2, &device).unwrap(), step);
    let mutant = dir.join("mutant").join(format!("step_{step:08}"));
    std::fs::create_dir_all(&mutant).unwrap();
    let mut rng = Rng(0x0dd_c0ffee);
    let t0 = std::time::Instant::now();
    let mut refused = 0;
    for k in 0..10_000 {
        let (mut m, mut o, mut st) = (model.clone(), optim.clone(), state.clone());
        let bytes_mutation = |b: &mut Vec<u8>, rng: &mut Rng| match rng.below(3) {
            0 => b.truncate(rng.below(b.len())),
            1 => {
                for _ in 0..1 + rng.below(8) {
                    let i = rng.below(b.len());
                    b[i] ^= 1 << rng.below(8);
                }
            }
            _ => {
                let i = rng.below(b.len());
                b.splice(i..i, (0..rng.below(64)).map(|_| rng.next() as u8));
            }
        };
        match rng.below(5) {
            0 => st = mutate_text(&st, &mut rng),
            1 => bytes_mutation(&mut m, &mut rng),
            2 => bytes_mutation(&mut o, &mut rng),
            // Re-sealed: the checksums match, so the loaders must judge the contents.
            3 => {
                bytes_mutation(&mut m, &mut rng);
                st = reseal(&st, "model_crc32", &m);
            }
            _ => {
                bytes_mutation(&mut o, &mut rng);
                st = reseal(&st, "optimizer_crc32", &o);
            }
        }
        for (f, b) in [("model.bpk", &m), ("optimizer.bin", &o), ("state.toml", &st.into_bytes())] {
            std::fs::write(mutant.join(f), b).unwrap();
        }
        let full = k % 50 == 0;
        let r = catch_unwind(AssertUnwindSafe(|| {
            if full {
                physskin_train::check_resumable(&config, &mutant, 2, &device).map(|_| ())
            } else {
                physskin_train::verify_checkpoint(&mutant).map(|_| ())
            }
        }));
        match r {
            Err(_) => panic!("checkpoint mutant {k} panicked"),
            Ok(Err(e)) => {
                let msg = e.to_string();
                assert!(msg.contains(&format!("step_{step:08}")), "does not name the file: {msg}");
                refused += 1;
            }
            Ok(Ok(())) => {}
        }
    }
    assert!(refused > 5_000, "only {refused} of 10000 checkpoint mutants refused");
    assert!(t0.elapsed().as_secs() < 60, "fuzzing took {:?}", t0.elapsed());
}

/// `state.toml` with `key`'s CRC replaced by that of `bytes`.
fn reseal(state: &str, key: &str, bytes: &[u8]) -> String {
    state
        .lines()
        .map(|l| {
            if l.starts_with(key) {
                format!("{key} = {}", crc32fast_hash(bytes))
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// CRC-32 (IEEE), as the export container uses, so a mutant can be re-sealed.
fn crc32fast_hash(bytes: &[u8]) -> u32 {
    let mut crc = 0xffff_ffffu32;
    for &b in bytes {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = if crc & 1 != 0 { (crc >> 1) ^ 0xedb8_8320 } else { crc >> 1 };
        }
    }
    !crc
}
