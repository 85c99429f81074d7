//! The machine log: CSV with a header, one row per sample (docs/identify.md, "Log format").
//!
//! Required columns: `t` (s, strictly increasing), `u_boom,u_arm,u_bucket` (valve
//! commands in [-1, 1], held from their row to the next), `q_boom_deg,q_arm_deg,
//! q_bucket_deg` (joint angles as the resolvers give them, deg). Optional columns: the
//! chamber and pump pressures ([`PRESSURE_COLUMNS`], Pa gauge; an empty field is a
//! missing sample), `payload_kg` (kg in the bucket) and `soil` (1 where the bucket works a
//! soil surface, 0 in free space). Other columns are ignored; lines starting with `#` are
//! comments. Sampling may be uneven; a gap longer than the reader's `max_gap_s` splits the
//! log into sections that no fit segment crosses.

use excavator_env::csvfmt::Float;
use std::io::Write;

/// The chamber and pump pressure columns, Pa gauge, in the order of [`Sample::p`].
pub const PRESSURE_COLUMNS: [&str; 8] = [
    "p_head_boom_pa",
    "p_head_arm_pa",
    "p_head_bucket_pa",
    "p_rod_boom_pa",
    "p_rod_arm_pa",
    "p_rod_bucket_pa",
    "p_pump1_pa",
    "p_pump2_pa",
];

/// The command columns, in link order.
pub const COMMAND_COLUMNS: [&str; 3] = ["u_boom", "u_arm", "u_bucket"];
/// The joint-angle columns, deg, in link order.
pub const ANGLE_COLUMNS: [&str; 3] = ["q_boom_deg", "q_arm_deg", "q_bucket_deg"];

/// Admissible pressure samples, Pa gauge: -10 bar to 1,000 bar (admissible: full vacuum,
/// -1 bar, less up to 9 bar of transducer noise, the most `sensors.pressure_noise_pa`
/// admits; the plant's reliefs crack at 343 bar).
pub const PRESSURE_RANGE_PA: [f64; 2] = [-1.0e6, 1.0e8];
/// Admissible payload, kg (the scenario's payload range, 0-5,000 kg).
pub const PAYLOAD_RANGE_KG: [f64; 2] = [0.0, 5000.0];
/// How far a logged angle may lie outside the joint range its stroke allows, deg: the
/// end stops' penetration when a joint runs into its stop (1.1 deg seen with the arm
/// driven into its upper stop at full flow, `excavator simulate --log-out` of the
/// excitation with no margin on a plant 20 % faster than the base; 0.3 deg with the
/// bucket curled into its stop against gravel), with room for a stop up to four times
/// softer than the model's and a machine whose stops lie a little off the base's
/// geometry, plus two counts of a 12-bit resolver (0.18 deg) (estimated). Farther out, the
/// log is of another machine or in other units. The rows at the stops are then left out
/// of the fit, or fitted (`crate::stops`).
pub const ANGLE_TOLERANCE_DEG: f64 = 5.0;

/// Why a log cannot be read. Rows are the file's line numbers (the header is line 1 when
/// no comment precedes it); columns are named by their header.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LogError {
    /// The file could not be read.
    #[error("{file}: cannot read: {message}")]
    Io {
        /// The file.
        file: String,
        /// The OS error.
        message: String,
    },
    /// No header, or no data row.
    #[error("{file}: {what}")]
    Empty {
        /// The file.
        file: String,
        /// What is missing.
        what: &'static str,
    },
    /// A required column is missing from the header.
    #[error("{file}: missing column `{column}` (required: t, u_boom, u_arm, u_bucket, q_boom_deg, q_arm_deg, q_bucket_deg)")]
    MissingColumn {
        /// The file.
        file: String,
        /// The column.
        column: &'static str,
    },
    /// A column appears twice in the header.
    #[error("{file}: column `{column}` appears twice in the header")]
    DuplicateColumn {
        /// The file.
        file: String,
        /// The column.
        column: String,
    },
    /// A row has more or fewer fields than the header.
    #[error("{file}: row {row}: {found} fields, the header has {expected}")]
    FieldCount {
        /// The file.
        file: String,
        /// Line number.
        row: usize,
        /// Fields in the header.
        expected: usize,
        /// Fields in the row.
        found: usize,
    },
    /// A field is not a number (or is empty where a value is required).
    #[error("{file}: row {row}, column {column}: `{text}` is not a number")]
    NotANumber {
        /// The file.
        file: String,
        /// Line number.
        row: usize,
        /// The column.
        column: String,
        /// The field's text.
        text: String,
    },
    /// A field is NaN or infinite.
    #[error("{file}: row {row}, column {column}: {value} is not finite")]
    NonFinite {
        /// The file.
        file: String,
        /// Line number.
        row: usize,
        /// The column.
        column: String,
        /// The value.
        value: f64,
    },
    /// Time does not increase from the previous row.
    #[error(
        "{file}: row {row}, column t: {t} s does not increase from the previous row's {previous} s"
    )]
    TimeNotIncreasing {
        /// The file.
        file: String,
        /// Line number.
        row: usize,
        /// This row's time, s.
        t: f64,
        /// The previous row's time, s.
        previous: f64,
    },
    /// A value lies outside its admissible range.
    #[error("{file}: row {row}, column {column}: {value} is outside {range}")]
    OutOfRange {
        /// The file.
        file: String,
        /// Line number.
        row: usize,
        /// The column.
        column: String,
        /// The value (in the column's unit).
        value: f64,
        /// The admissible range and why.
        range: String,
    },
}

/// One sample of a log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Time, s.
    pub t: f64,
    /// Valve commands held from this sample to the next (boom, arm, bucket), 1.
    pub u: [f64; 3],
    /// Joint angles as the resolvers give them, rad.
    pub q: [f64; 3],
    /// Pressures in the order of [`PRESSURE_COLUMNS`], Pa gauge; `None` where not logged.
    pub p: [Option<f64>; 8],
    /// Payload in the bucket, kg; `None` where the log has no `payload_kg` column.
    pub payload_kg: Option<f64>,
    /// Whether the bucket works a soil surface; `None` where the log has no `soil` column.
    pub soil: Option<bool>,
}

/// A log read from a file.
#[derive(Debug, Clone, PartialEq)]
pub struct Log {
    /// Where it came from (the file name).
    pub source: String,
    /// The samples, in time order.
    pub samples: Vec<Sample>,
    /// Which pressure channels the header has.
    pub pressure_logged: [bool; 8],
}

/// What a log's values are checked against: the joint ranges of the base parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Joint ranges (boom, arm, bucket) `[min, max]`, rad.
    pub joint_range_rad: [[f64; 2]; 3],
}

impl Limits {
    /// The joint ranges of the plant built from `params`.
    pub fn of(params: &excavator_env::PlantParams) -> Result<Self, excavator_env::ParamError> {
        let plant = excavator_env::Plant::new(params.clone())?;
        Ok(Self {
            joint_range_rad: [0, 1, 2].map(|i| plant.linkage().joint_range(i)),
        })
    }
}

impl Log {
    /// Reads the file at `path` ([`Log::parse`]).
    pub fn read(path: &std::path::Path, limits: &Limits) -> Result<Self, LogError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| LogError::Io {
            file: file.clone(),
            message: e.to_string(),
        })?;
        Self::parse(&text, &file, limits)
    }

    /// Parses the CSV `text` (named `file` in errors). Every value is checked: numbers,
    /// finite, time strictly increasing, commands in [-1, 1], angles within the joint range
    /// (with [`ANGLE_TOLERANCE_DEG`]), pressures in [`PRESSURE_RANGE_PA`], payload in
    /// [`PAYLOAD_RANGE_KG`], soil 0 or 1. The first bad value is the error.
    pub fn parse(text: &str, file: &str, limits: &Limits) -> Result<Self, LogError> {
        let f = || file.to_string();
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(n, l)| (n + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
        let (_, header) = lines.next().ok_or(LogError::Empty {
            file: f(),
            what: "no header",
        })?;
        let cols: Vec<&str> = header.split(',').map(str::trim).collect();
        for (k, c) in cols.iter().enumerate() {
            if cols[..k].contains(c) {
                return Err(LogError::DuplicateColumn {
                    file: f(),
                    column: c.to_string(),
                });
            }
        }
        let find = |name: &'static str| cols.iter().position(|c| *c == name);
        let need = |name: &'static str| {
            find(name).ok_or(LogError::MissingColumn {
                file: f(),
                column: name,
            })
        };
        let i_t = need("t")?;
        let i_u = [
            need(COMMAND_COLUMNS[0])?,
            need(COMMAND_COLUMNS[1])?,
            need(COMMAND_COLUMNS[2])?,
        ];
        let i_q = [
            need(ANGLE_COLUMNS[0])?,
            need(ANGLE_COLUMNS[1])?,
            need(ANGLE_COLUMNS[2])?,
        ];
        let i_p = PRESSURE_COLUMNS.map(find);
        let i_payload = find("payload_kg");
        let i_soil = find("soil");
        let tol = ANGLE_TOLERANCE_DEG;
        let mut samples: Vec<Sample> = Vec::new();
        for (row, line) in lines {
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            if fields.len() != cols.len() {
                return Err(LogError::FieldCount {
                    file: f(),
                    row,
                    expected: cols.len(),
                    found: fields.len(),
                });
            }
            let num = |k: usize| -> Result<f64, LogError> {
                let s = fields[k];
                let v: f64 = s.parse().map_err(|_| LogError::NotANumber {
                    file: f(),
                    row,
                    column: cols[k].to_string(),
                    text: s.to_string(),
                })?;
                if v.is_finite() {
                    Ok(v)
                } else {
                    Err(LogError::NonFinite {
                        file: f(),
                        row,
                        column: cols[k].to_string(),
                        value: v,
                    })
                }
            };
            let within = |k: usize, v: f64, lo: f64, hi: f64, why: &str| {
                if (lo..=hi).contains(&v) {
                    Ok(v)
                } else {
                    Err(LogError::OutOfRange {
                        file: f(),
                        row,
                        column: cols[k].to_string(),
                        value: v,
                        range: format!("[{lo}, {hi}] ({why})"),
                    })
                }
            };
            let t = num(i_t)?;
            if let Some(prev) = samples.last() {
                if t <= prev.t {
                    return Err(LogError::TimeNotIncreasing {
                        file: f(),
                        row,
                        t,
                        previous: prev.t,
                    });
                }
            }
            let mut u = [0.0; 3];
            let mut q = [0.0; 3];
            for j in 0..3 {
                u[j] = within(i_u[j], num(i_u[j])?, -1.0, 1.0, "valve command")?;
                let [lo, hi] = limits.joint_range_rad[j].map(f64::to_degrees);
                let (lo, hi) = (lo - tol, hi + tol);
                let why = format!("deg: the joint range of the base parameters +/- {tol} deg");
                q[j] = within(i_q[j], num(i_q[j])?, lo, hi, &why)?.to_radians();
            }
            let mut p = [None; 8];
            for (c, slot) in i_p.iter().zip(p.iter_mut()) {
                if let Some(k) = *c {
                    if !fields[k].is_empty() {
                        let [lo, hi] = PRESSURE_RANGE_PA;
                        *slot = Some(within(k, num(k)?, lo, hi, "Pa gauge")?);
                    }
                }
            }
            let payload_kg = match i_payload {
                Some(k) => {
                    let [lo, hi] = PAYLOAD_RANGE_KG;
                    Some(within(k, num(k)?, lo, hi, "kg")?)
                }
                None => None,
            };
            let soil = match i_soil {
                Some(k) => {
                    let v = num(k)?;
                    if v != 0.0 && v != 1.0 {
                        return Err(LogError::OutOfRange {
                            file: f(),
                            row,
                            column: cols[k].to_string(),
                            value: v,
                            range: "{0, 1} (the soil flag)".into(),
                        });
                    }
                    Some(v == 1.0)
                }
                None => None,
            };
            samples.push(Sample {
                t,
                u,
                q,
                p,
                payload_kg,
                soil,
            });
        }
        if samples.len() < 2 {
            return Err(LogError::Empty {
                file: f(),
                what: "fewer than two data rows",
            });
        }
        Ok(Self {
            source: file.to_string(),
            samples,
            pressure_logged: i_p.map(|c| c.is_some()),
        })
    }

    /// Duration from the first to the last sample, s.
    pub fn duration(&self) -> f64 {
        self.samples.last().map_or(0.0, |s| s.t) - self.samples.first().map_or(0.0, |s| s.t)
    }
}

/// Writes logs in the format [`Log::parse`] reads: the header with the pressure columns,
/// `payload_kg` and `soil`, then [`LogWriter::row`] for each sample.
pub struct LogWriter<W: Write> {
    out: W,
    pressures: bool,
}

impl<W: Write> LogWriter<W> {
    /// Writes the header; `pressures` says whether the pressure columns are written.
    pub fn new(mut out: W, pressures: bool) -> std::io::Result<Self> {
        let mut h: Vec<&str> = vec!["t"];
        h.extend(COMMAND_COLUMNS);
        h.extend(ANGLE_COLUMNS);
        if pressures {
            h.extend(PRESSURE_COLUMNS);
        }
        h.extend(["payload_kg", "soil"]);
        writeln!(out, "{}", h.join(","))?;
        Ok(Self { out, pressures })
    }

    /// Writes one sample (angles converted to deg); pressures that are `None` are left
    /// empty, as are a payload and a soil flag that are `None`.
    pub fn row(&mut self, s: &Sample) -> std::io::Result<()> {
        let mut fields: Vec<String> = vec![Float(s.t).to_string()];
        fields.extend(s.u.iter().map(|v| Float(*v).to_string()));
        fields.extend(s.q.iter().map(|v| Float(v.to_degrees()).to_string()));
        let opt = |v: Option<f64>| v.map_or(String::new(), |v| Float(v).to_string());
        if self.pressures {
            fields.extend(s.p.iter().map(|v| opt(*v)));
        }
        fields.push(opt(s.payload_kg));
        fields.push(s.soil.map_or(String::new(), |b| u8::from(b).to_string()));
        writeln!(self.out, "{}", fields.join(","))
    }

    /// The writer back.
    pub fn into_inner(self) -> W {
        self.out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> Limits {
        Limits::of(&excavator_env::PlantParams::default()).unwrap()
    }

    const HEAD: &str = "t,u_boom,u_arm,u_bucket,q_boom_deg,q_arm_deg,q_bucket_deg";

    fn parse(rows: &str) -> Result<Log, LogError> {
        Log::parse(&format!("{HEAD}\n{rows}"), "x.csv", &limits())
    }

    #[test]
    fn reads_uneven_sampling_comments_optional_columns_in_any_order() {
        let text = "# a machine log\nq_arm_deg,t,u_boom,u_arm,u_bucket,q_boom_deg,q_bucket_deg,p_pump1_pa,soil,extra\n\
                    60,0,0,0,0,20,50,2e6,0,x\n60.1,0.013,0.5,0,0,20,50,,1,y\n60.2,0.05,0.5,0,-1,20.5,50,2.5e6,1,z\n";
        let log = Log::parse(text, "m.csv", &limits()).unwrap();
        assert_eq!(log.samples.len(), 3);
        let s = &log.samples[1];
        assert_eq!((s.t, s.u), (0.013, [0.5, 0.0, 0.0]));
        assert!((s.q[1] - 60.1f64.to_radians()).abs() < 1e-15);
        assert_eq!(s.p[6], None);
        assert_eq!(log.samples[2].p[6], Some(2.5e6));
        assert_eq!(s.soil, Some(true));
        assert_eq!(s.payload_kg, None);
        assert_eq!(
            log.pressure_logged,
            [false, false, false, false, false, false, true, false]
        );
        assert!((log.duration() - 0.05).abs() < 1e-15);
    }

    #[test]
    fn bad_rows_name_the_row_and_the_column() {
        let cases: [(&str, &str); 7] = [
            (
                "0,0,0,0,20,60,50\n0,0,0,0,20,60,50",
                "row 3, column t: 0 s does not increase",
            ),
            (
                "0,0,0,0,20,60,50\n0.1,0,NaN,0,20,60,50",
                "row 3, column u_arm: NaN is not finite",
            ),
            (
                "0,0,0,0,20,60,50\n0.1,0,0,0,20,60,",
                "row 3, column q_bucket_deg: `` is not a number",
            ),
            (
                "0,0,0,0,20,60,50\n0.1,0,0,0,20,175,50",
                "row 3, column q_arm_deg: 175 is outside",
            ),
            (
                "0,0,0,0,20,60,50\n0.1,1.5,0,0,20,60,50",
                "row 3, column u_boom: 1.5 is outside",
            ),
            (
                "0,0,0,0,20,60,50\n0.1,0,0,20,60,50",
                "row 3: 6 fields, the header has 7",
            ),
            ("0,0,0,0,20,60,50", "fewer than two data rows"),
        ];
        for (rows, want) in cases {
            let e = parse(rows).unwrap_err().to_string();
            assert!(e.contains(want), "{rows}: {e}");
            assert!(e.starts_with("x.csv"), "{e}");
        }
        let e = Log::parse(
            "t,u_boom,u_arm,q_boom_deg,q_arm_deg,q_bucket_deg\n",
            "y.csv",
            &limits(),
        )
        .unwrap_err();
        assert_eq!(
            e,
            LogError::MissingColumn {
                file: "y.csv".into(),
                column: "u_bucket"
            }
        );
        let e = Log::parse(&format!("{HEAD},t\n"), "z.csv", &limits()).unwrap_err();
        assert!(e.to_string().contains("`t` appears twice"), "{e}");
        let e = Log::parse(
            &format!("{HEAD},soil\n0,0,0,0,20,60,50,2\n0.1,0,0,0,20,60,50,0"),
            "s.csv",
            &limits(),
        )
        .unwrap_err();
        assert!(
            e.to_string().contains("row 2, column soil: 2 is outside"),
            "{e}"
        );
        let e = Log::parse(
            &format!("{HEAD},p_rod_arm_pa\n0,0,0,0,20,60,50,-2e6\n0.1,0,0,0,20,60,50,0"),
            "p.csv",
            &limits(),
        )
        .unwrap_err();
        assert!(e.to_string().contains("column p_rod_arm_pa"), "{e}");
    }

    #[test]
    fn the_writer_writes_what_the_reader_reads() {
        let samples = [0.0, 0.01, 0.02].map(|t| Sample {
            t,
            u: [0.25, -1.0, 0.0],
            q: [0.35, 1.05, 0.87],
            p: [
                Some(1e5),
                Some(-2.5e4),
                None,
                None,
                None,
                None,
                Some(3.2e6),
                Some(1.7e6),
            ],
            payload_kg: Some(120.0),
            soil: Some(false),
        });
        let mut w = LogWriter::new(Vec::new(), true).unwrap();
        for s in &samples {
            w.row(s).unwrap();
        }
        let text = String::from_utf8(w.into_inner()).unwrap();
        let log = Log::parse(&text, "w.csv", &limits()).unwrap();
        for (a, b) in log.samples.iter().zip(&samples) {
            assert_eq!(
                (a.t, a.u, a.p, a.payload_kg, a.soil),
                (b.t, b.u, b.p, b.payload_kg, b.soil)
            );
            for j in 0..3 {
                assert!((a.q[j] - b.q[j]).abs() < 1e-15);
            }
        }
    }
}
