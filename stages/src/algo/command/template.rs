//! The command line template: parsing, the load-time checks and substitution.
//!
//! Parsing is separate from filling so the planner can reject a bad template (unknown
//! placeholder, reserved or unsubstitutable parameter) before anything runs, with the
//! same rules the run uses.

use std::path::Path;

use super::deps::rel_path;
use super::params::{CommandParams, Invalid};

/// Placeholders flow fills itself; parameters may not use these names. `{seed}` is the
/// task's 64-bit seed (the first 8 bytes of its key, little-endian); `{seed32}` is its low
/// 32 bits (the first 4 bytes), a number in `0..=4294967295` for the many libraries whose
/// seeds must fit in 32 bits (`np.random.seed`, `d3rlpy.seed`, `torch.manual_seed` takes
/// either). Both are deterministic: the same task gets the same seeds on every machine.
/// `{threads}` is the pair's `threads` setting (1 unless set), the number of cores the
/// command may use; the same number is in its `OMP_NUM_THREADS`, `MKL_NUM_THREADS` and
/// `OPENBLAS_NUM_THREADS` (pass it to `torch.set_num_threads` too).
/// `{python}` is the interpreter flow runs its Python worker with (`$FLOW_PYTHON`, else
/// the environment of `scripts/python-env.sh`): on a gymnasium pipeline, the one whose
/// libraries' versions are in the task's key.
pub(super) const RESERVED: &[&str] = &["train", "policy", "seed", "seed32", "python"];

/// Settings of the pair that are not substituted, so `{name}` of them is an error rather
/// than, say, a JSON array pasted into a shell line.
const SETTINGS: &[&str] = &["timeout", "deps"];

/// A piece of a parsed template.
#[derive(Debug, PartialEq)]
enum Piece {
    /// Text copied as is.
    Text(String),
    /// A `{name}` placeholder.
    Name(String),
}

/// Splits a template into text and placeholders: `{{`/`}}` are literal braces, `${` is
/// left to the shell, and braces that do not enclose a bare `[A-Za-z0-9_]+` are text.
fn parse(template: &str) -> Vec<Piece> {
    let chars: Vec<char> = template.chars().collect();
    let mut pieces = Vec::new();
    let mut text = String::new();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let next = chars.get(i + 1).copied();
        match (c, next) {
            ('{', Some('{')) | ('}', Some('}')) => {
                text.push(c);
                i += 2;
            }
            ('$', Some('{')) => {
                text.push_str("${");
                i += 2;
            }
            ('{', _) => {
                let end = chars[i + 1..]
                    .iter()
                    .position(|ch| !(ch.is_ascii_alphanumeric() || *ch == '_'))
                    .map(|k| i + 1 + k);
                match end {
                    Some(e) if e > i + 1 && chars[e] == '}' => {
                        if !text.is_empty() {
                            pieces.push(Piece::Text(std::mem::take(&mut text)));
                        }
                        pieces.push(Piece::Name(chars[i + 1..e].iter().collect()));
                        i = e + 1;
                    }
                    _ => {
                        text.push(c);
                        i += 1;
                    }
                }
            }
            _ => {
                text.push(c);
                i += 1;
            }
        }
    }
    if !text.is_empty() {
        pieces.push(Piece::Text(text));
    }
    pieces
}

/// Every load-time rule of the template: no parameter named like a placeholder flow
/// fills, every placeholder known, every substituted parameter a scalar.
pub(super) fn check(p: &CommandParams) -> Result<(), Invalid> {
    if let Some(name) = RESERVED.iter().find(|n| p.vars.contains_key(**n)) {
        return Err(Invalid::new(
            name,
            format!("`{name}` is a placeholder flow fills itself; give the parameter another name"),
        ));
    }
    for piece in parse(&p.command) {
        if let Piece::Name(name) = piece {
            resolve(p, &name, &Fill::none())?;
        }
    }
    Ok(())
}

/// What flow fills in: `train` and `policy` are absolute paths in the work directory,
/// `python` the worker's interpreter.
struct Fill<'a> {
    train: &'a Path,
    policy: &'a Path,
    python: &'a Path,
    seed: u64,
}

impl Fill<'static> {
    /// For the load-time check, which fills nothing.
    fn none() -> Fill<'static> {
        let empty = Path::new("");
        Fill {
            train: empty,
            policy: empty,
            python: empty,
            seed: 0,
        }
    }
}

/// Fills the template.
pub(super) fn expand(
    p: &CommandParams,
    train: &Path,
    policy: &Path,
    python: &Path,
    seed: u64,
) -> Result<String, Invalid> {
    check(p)?;
    let fill = Fill {
        train,
        policy,
        python,
        seed,
    };
    let mut out = String::with_capacity(p.command.len() + 64);
    for piece in parse(&p.command) {
        match piece {
            Piece::Text(t) => out.push_str(&t),
            Piece::Name(name) => out.push_str(&resolve(p, &name, &fill)?),
        }
    }
    Ok(out)
}

/// The text of one placeholder.
fn resolve(p: &CommandParams, name: &str, fill: &Fill<'_>) -> Result<String, Invalid> {
    match name {
        "train" => Ok(shell_word(&fill.train.to_string_lossy())),
        "policy" => Ok(shell_word(&fill.policy.to_string_lossy())),
        "python" => Ok(shell_word(&fill.python.to_string_lossy())),
        "seed" => Ok(fill.seed.to_string()),
        "seed32" => Ok(seed32(fill.seed).to_string()),
        "threads" => Ok(p.threads.to_string()),
        "script" if p.script.is_some() => {
            let script = p.script.as_deref().unwrap_or_default();
            // The script appears at its normalised relative path in the work directory,
            // which is where the command runs.
            let rel = rel_path(script).map_err(|msg| Invalid::new("script", msg))?;
            Ok(shell_word(&rel))
        }
        _ if SETTINGS.contains(&name) => Err(Invalid::new(
            "command",
            format!(
                "`{{{name}}}` is not a placeholder: `{name}` is a setting of the pair, not \
                 passed to the command"
            ),
        )),
        _ => match p.vars.get(name) {
            Some(v) => value_text(name, v),
            None => {
                let mut known: Vec<&str> = RESERVED.to_vec();
                if p.script.is_some() {
                    known.push("script");
                }
                known.push("threads");
                known.extend(p.vars.keys().map(String::as_str));
                known.sort_unstable();
                let hint = if name == "script" {
                    " (set `script:` to the program's path)"
                } else {
                    ""
                };
                Err(Invalid::new(
                    "command",
                    format!(
                        "unknown placeholder `{{{name}}}` in the command{hint}; known: {}",
                        known.join(", ")
                    ),
                ))
            }
        },
    }
}

/// `{seed32}` of a task whose `{seed}` is `seed`: its low 32 bits.
pub(super) fn seed32(seed: u64) -> u64 {
    seed & u64::from(u32::MAX)
}

/// The text a parameter value is substituted as, or why it cannot be.
fn value_text(name: &str, v: &serde_json::Value) -> Result<String, Invalid> {
    match v {
        serde_json::Value::Number(n) => Ok(n.to_string()),
        serde_json::Value::String(s) => Ok(s.clone()),
        serde_json::Value::Bool(b) => Ok(b.to_string()),
        other => {
            let what = match other {
                serde_json::Value::Array(_) => "an array",
                serde_json::Value::Object(_) => "an object",
                _ => "null",
            };
            Err(Invalid::new(
                name,
                format!(
                    "`{name}` is {what} but `{{{name}}}` substitutes it into the command; only \
                     numbers, strings and booleans can be"
                ),
            ))
        }
    }
}

/// Quotes a word for `sh` when it holds characters outside `[A-Za-z0-9_./-]`.
fn shell_word(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '/' | '-'))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(command: &str, vars: &[(&str, serde_json::Value)]) -> CommandParams {
        let mut p = CommandParams::new(command);
        p.vars = vars
            .iter()
            .map(|(k, v)| (k.to_string(), v.clone()))
            .collect();
        p
    }

    #[test]
    fn fills_numbers_strings_seed_and_braces() {
        let p = params(
            "run {a} {b} {flag} {seed} {{x}} ${HOME} awk '{ print $1 }' {}",
            &[
                ("a", serde_json::json!(3)),
                ("b", serde_json::json!("two words")),
                ("flag", serde_json::json!(true)),
            ],
        );
        let s = expand(&p, Path::new("/t"), Path::new("/p q"), Path::new("/py"), 9).unwrap();
        assert_eq!(
            s,
            "run 3 two words true 9 {x} ${HOME} awk '{ print $1 }' {}"
        );
        let p = params("cat {train} > {policy}", &[]);
        let s = expand(
            &p,
            Path::new("/a/t.json"),
            Path::new("/p q/x"),
            Path::new("/py"),
            0,
        )
        .unwrap();
        assert_eq!(s, "cat /a/t.json > '/p q/x'");
        assert_eq!(shell_word("it's"), r"'it'\''s'");
    }

    #[test]
    fn seed32_is_the_low_32_bits_of_seed() {
        // The 64-bit seed the issue's `np.random.seed` refused.
        let seed = 15_736_031_204_415_197_444_u64;
        let p = params("train --seed {seed32} --long-seed {seed}", &[]);
        let s = expand(&p, Path::new("/t"), Path::new("/p"), Path::new("/py"), seed).unwrap();
        assert_eq!(
            s,
            format!("train --seed {} --long-seed {seed}", seed % (1 << 32))
        );
        assert_eq!(seed32(seed), 0xE1A1_5104);
        assert_eq!(seed32(u64::MAX), u64::from(u32::MAX));
        assert_eq!(seed32(42), 42);
    }

    #[test]
    fn python_is_the_workers_interpreter() {
        let p = params("{python} train.py", &[]);
        let py = Path::new("/env 1/bin/python");
        assert_eq!(
            expand(&p, Path::new("/t"), Path::new("/p"), py, 0).unwrap(),
            "'/env 1/bin/python' train.py"
        );
    }

    #[test]
    fn threads_is_the_setting() {
        let mut p = params("train -j {threads}", &[]);
        assert_eq!(
            expand(&p, Path::new("/t"), Path::new("/p"), Path::new("/py"), 0).unwrap(),
            "train -j 1"
        );
        p.threads = 4;
        assert_eq!(
            expand(&p, Path::new("/t"), Path::new("/p"), Path::new("/py"), 0).unwrap(),
            "train -j 4"
        );
    }

    #[test]
    fn script_is_its_normalised_relative_path() {
        let mut p = params("python3 {script} --x {x}", &[("x", serde_json::json!(0.5))]);
        p.script = Some("./bin//train me.py".into());
        let s = expand(&p, Path::new("/t"), Path::new("/p"), Path::new("/py"), 0).unwrap();
        assert_eq!(s, "python3 'bin/train me.py' --x 0.5");
    }

    #[test]
    fn unknown_placeholder_names_itself_and_the_known_ones() {
        let p = params("echo {lr}", &[("smoothing", serde_json::json!(1))]);
        let e = check(&p).unwrap_err();
        assert_eq!(e.field, "command");
        assert!(
            e.msg.contains("`{lr}`")
                && e.msg
                    .contains("policy, python, seed, seed32, smoothing, threads, train"),
            "{}",
            e.msg
        );
        // `{script}` without `script:` says what is missing.
        let e = check(&params("python3 {script}", &[])).unwrap_err();
        assert!(e.msg.contains("set `script:`"), "{}", e.msg);
        // Settings are not placeholders.
        for name in ["timeout", "deps"] {
            let e = check(&params(&format!("echo {{{name}}}"), &[])).unwrap_err();
            assert_eq!(e.field, "command");
            assert!(e.msg.contains("not a placeholder"), "{}", e.msg);
        }
    }

    #[test]
    fn reserved_parameter_names_are_refused_even_unused() {
        for name in RESERVED {
            let e = check(&params("true", &[(name, serde_json::json!(1))])).unwrap_err();
            assert_eq!(e.field, *name);
            assert!(e.msg.contains("fills itself"), "{}", e.msg);
        }
    }

    #[test]
    fn only_scalars_are_substituted() {
        for (v, what) in [
            (serde_json::json!([1, 2]), "an array"),
            (serde_json::json!({"a": 1}), "an object"),
            (serde_json::Value::Null, "null"),
        ] {
            let e = check(&params("run {layers}", &[("layers", v.clone())])).unwrap_err();
            assert_eq!(e.field, "layers");
            assert!(
                e.msg.contains(what) && e.msg.contains("{layers}"),
                "{}",
                e.msg
            );
            // Not substituted, it is only part of the key.
            check(&params("run", &[("layers", v)])).unwrap();
        }
    }

    #[test]
    fn parse_keeps_text_between_placeholders() {
        assert_eq!(
            parse("a{x}b{{c}}"),
            vec![
                Piece::Text("a".into()),
                Piece::Name("x".into()),
                Piece::Text("b{c}".into())
            ]
        );
        assert_eq!(parse("{ x}{-}{"), vec![Piece::Text("{ x}{-}{".into())]);
    }
}
