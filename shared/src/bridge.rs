//! The slow-fast bridge: graph-alignment confidence `C_t` (Algorithm 1 and Eq. 10-12 of
//! the paper, as corrected in DESIGN.md).
//!
//! Time nodes `T` are the perceived steps `1..=t`; the imagined graph at step `k` is the
//! imagined graph of the subgoal that was active at step `k`. Objects `O` are the
//! normalised labels seen in either graph at any step.
//!
//! - `Q` counts, over `T x O`, `(o in G^p_k, o in G^i_k)`;
//! - `P` counts, over pairs `k < l` of `T`, `(G^p_k and G^p_l share an object,
//!   G^i_k and G^i_l share an object)`;
//! - both are normalised to sum 1 (an empty matrix stays zero); `x[i][j]` has
//!   `i` = perceived, `j` = imagined;
//! - `psi(x) = (sqrt(x11 x00) - sqrt(x10 x01))^2` when `sqrt(x11 x00) >= sqrt(x10 x01)`
//!   (positive correlation) and `0` otherwise: the raw Bhattacharyya form is symmetric
//!   and would give full marks to graphs that disagree everywhere;
//! - with `n = |T|`, `m = |O|`: `bound = min(1, exp(2 ln n - 2 m psi_a - 2 n p11))` and
//!   `C_t = 1 - bound`.
//!
//! **Deviation from the paper.** The paper prints the exponent as
//! `-2 log n + 2 m psi_a + 2 n p11`. With those signs more agreement (larger `psi_a`,
//! larger `p11`) would *raise* the error bound and lower the confidence. The transposition
//! term of the union bound in attributed graph alignment (Zhang, Wang, Wang, Wang,
//! arXiv 2102.00665) is `n^2 exp(-2 m psi_a - ...)`, i.e. the signs used here.
//!
//! [`BoundKind::Psi`] is our candidate improvement (ablation `bound-psi`): `- n psi_u` in
//! place of `- 2 n p11`, which rewards agreement of the temporal structure rather than
//! its mere presence.
//!
//! [`Bridge`] is incremental: per-step object sets are bitsets, and pushing step `t` costs
//! `O(t * |O| / 64)` word operations. [`compute`] is the literal Algorithm 1 on hash sets,
//! kept as the reference the tests compare against.

use serde::{Deserialize, Serialize};
use std::collections::{BTreeSet, HashMap};

/// Which error bound turns `psi` into a confidence.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BoundKind {
    /// `exp(2 ln n - 2 m psi_a - 2 n p11)` (the paper, signs corrected).
    #[default]
    Paper,
    /// `exp(2 ln n - 2 m psi_a - n psi_u)`.
    Psi,
}

/// Everything the bridge computed at one step; also the output of
/// `sfco-edge confidence`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct BridgeReport {
    pub n: u32,
    pub m: u32,
    pub p: [[f64; 2]; 2],
    pub q: [[f64; 2]; 2],
    pub psi_u: f64,
    pub psi_a: f64,
    pub exponent: f64,
    pub bound: f64,
    /// `1 - bound` as the bridge computes it; the edge's trigger may cap it further
    /// (its progress term), and then reports its own `C_t` here.
    pub confidence: f64,
}

impl BridgeReport {
    /// The bridge's own confidence, `1 - bound`, whatever `confidence` says; 0 when the
    /// bound is vacuous (not enough agreement to say anything).
    pub fn alignment(&self) -> f64 {
        1.0 - self.bound
    }
}

/// `psi` with the positive-correlation rule.
pub fn psi(x: &[[f64; 2]; 2]) -> f64 {
    let agree = (x[1][1] * x[0][0]).sqrt();
    let disagree = (x[1][0] * x[0][1]).sqrt();
    if agree >= disagree {
        (agree - disagree).powi(2)
    } else {
        0.0
    }
}

fn normalise(counts: [[u64; 2]; 2]) -> [[f64; 2]; 2] {
    let total: u64 = counts.iter().flatten().sum();
    if total == 0 {
        return [[0.0; 2]; 2];
    }
    let t = total as f64;
    counts.map(|row| row.map(|c| c as f64 / t))
}

/// The report for raw counts; `n = 0` (no evidence) gives bound 1, confidence 0.
pub fn report(
    kind: BoundKind,
    n: u32,
    m: u32,
    p_counts: [[u64; 2]; 2],
    q_counts: [[u64; 2]; 2],
) -> BridgeReport {
    let p = normalise(p_counts);
    let q = normalise(q_counts);
    let psi_u = psi(&p);
    let psi_a = psi(&q);
    let exponent = if n == 0 {
        0.0
    } else {
        let nf = f64::from(n);
        let structure = match kind {
            BoundKind::Paper => 2.0 * nf * p[1][1],
            BoundKind::Psi => nf * psi_u,
        };
        2.0 * nf.ln() - 2.0 * f64::from(m) * psi_a - structure
    };
    let bound = exponent.exp().min(1.0);
    BridgeReport {
        n,
        m,
        p,
        q,
        psi_u,
        psi_a,
        exponent,
        bound,
        confidence: 1.0 - bound,
    }
}

/// A growable bitset over interned label ids.
#[derive(Debug, Clone, Default)]
struct Bits(Vec<u64>);

impl Bits {
    fn insert(&mut self, i: u32) {
        let w = (i / 64) as usize;
        if self.0.len() <= w {
            self.0.resize(w + 1, 0);
        }
        self.0[w] |= 1 << (i % 64);
    }
    fn intersects(&self, other: &Bits) -> bool {
        self.0.iter().zip(&other.0).any(|(a, b)| a & b != 0)
    }
    fn count(&self) -> u64 {
        self.0.iter().map(|w| u64::from(w.count_ones())).sum()
    }
    fn count_and(&self, other: &Bits) -> u64 {
        self.0
            .iter()
            .zip(&other.0)
            .map(|(a, b)| u64::from((a & b).count_ones()))
            .sum()
    }
}

/// Incremental bridge over one episode.
#[derive(Debug, Clone, Default)]
pub struct Bridge {
    kind: BoundKind,
    /// Raw label -> interned id of its normalised form.
    raw: HashMap<String, u32>,
    /// Normalised label -> id.
    ids: HashMap<String, u32>,
    perceived: Vec<Bits>,
    imagined: Vec<Bits>,
    /// `q11, q10, q01`; `q00` follows from `n m`.
    q_counts: [[u64; 2]; 2],
    p_counts: [[u64; 2]; 2],
    last: BridgeReport,
}

impl Bridge {
    pub fn new(kind: BoundKind) -> Self {
        Bridge {
            kind,
            ..Bridge::default()
        }
    }

    pub fn kind(&self) -> BoundKind {
        self.kind
    }

    /// Steps pushed so far.
    pub fn len(&self) -> usize {
        self.perceived.len()
    }

    pub fn is_empty(&self) -> bool {
        self.perceived.is_empty()
    }

    /// The report of the last step (all zero, confidence 0, before the first).
    pub fn last(&self) -> BridgeReport {
        if self.is_empty() {
            report(self.kind, 0, 0, [[0; 2]; 2], [[0; 2]; 2])
        } else {
            self.last
        }
    }

    fn intern(&mut self, raw: &str) -> Option<u32> {
        if let Some(&id) = self.raw.get(raw) {
            return Some(id);
        }
        let norm = crate::labels::normalize(raw);
        if norm.is_empty() {
            return None;
        }
        let next = self.ids.len() as u32;
        let id = *self.ids.entry(norm).or_insert(next);
        self.raw.insert(raw.to_owned(), id);
        Some(id)
    }

    fn bits<'a>(&mut self, labels: impl IntoIterator<Item = &'a str>) -> Bits {
        let mut bits = Bits::default();
        for label in labels {
            if let Some(id) = self.intern(label) {
                bits.insert(id);
            }
        }
        bits
    }

    /// Adds step `t` (perceived labels at `t`, labels of the imagined graph active at `t`;
    /// raw or normalised, duplicates ignored) and returns `C_t` with its ingredients.
    pub fn push<'a, 'b>(
        &mut self,
        perceived: impl IntoIterator<Item = &'a str>,
        imagined: impl IntoIterator<Item = &'b str>,
    ) -> BridgeReport {
        let p = self.bits(perceived);
        let i = self.bits(imagined);
        for (pk, ik) in self.perceived.iter().zip(&self.imagined) {
            let a = usize::from(pk.intersects(&p));
            let b = usize::from(ik.intersects(&i));
            self.p_counts[a][b] += 1;
        }
        let both = p.count_and(&i);
        self.q_counts[1][1] += both;
        self.q_counts[1][0] += p.count() - both;
        self.q_counts[0][1] += i.count() - both;
        self.perceived.push(p);
        self.imagined.push(i);

        let n = self.perceived.len() as u32;
        let m = self.ids.len() as u32;
        let mut q = self.q_counts;
        q[0][0] = u64::from(n) * u64::from(m) - q[1][1] - q[1][0] - q[0][1];
        self.last = report(self.kind, n, m, self.p_counts, q);
        self.last
    }
}

/// Algorithm 1 from scratch, on hash sets: the reference for [`Bridge`].
pub fn compute<S: AsRef<str>>(
    kind: BoundKind,
    perceived: &[Vec<S>],
    imagined: &[Vec<S>],
) -> BridgeReport {
    assert_eq!(
        perceived.len(),
        imagined.len(),
        "one imagined graph per step"
    );
    let set = |labels: &[S]| -> BTreeSet<String> {
        labels
            .iter()
            .map(|l| crate::labels::normalize(l.as_ref()))
            .filter(|l| !l.is_empty())
            .collect()
    };
    let gp: Vec<_> = perceived.iter().map(|s| set(s)).collect();
    let gi: Vec<_> = imagined.iter().map(|s| set(s)).collect();
    let objects: BTreeSet<&String> = gp.iter().chain(&gi).flatten().collect();

    let mut q = [[0u64; 2]; 2];
    for t in 0..gp.len() {
        for o in &objects {
            q[usize::from(gp[t].contains(*o))][usize::from(gi[t].contains(*o))] += 1;
        }
    }
    let mut p = [[0u64; 2]; 2];
    for tm in 0..gp.len() {
        for tn in tm + 1..gp.len() {
            let i = !gp[tm].is_disjoint(&gp[tn]);
            let j = !gi[tm].is_disjoint(&gi[tn]);
            p[usize::from(i)][usize::from(j)] += 1;
        }
    }
    report(kind, gp.len() as u32, objects.len() as u32, p, q)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    fn steps(s: &[&[&'static str]]) -> Vec<Vec<&'static str>> {
        s.iter().map(|x| x.to_vec()).collect()
    }

    #[test]
    fn psi_requires_positive_correlation() {
        assert!(close(psi(&[[0.25, 0.25], [0.25, 0.25]]), 0.0));
        assert!(close(psi(&[[0.5, 0.0], [0.0, 0.5]]), 0.25));
        // Anti-correlated: raw Bhattacharyya would give 0.25 too.
        assert_eq!(psi(&[[0.0, 0.5], [0.5, 0.0]]), 0.0);
    }

    #[test]
    fn hand_computed_two_steps() {
        // step 1: P={chair, table} I={chair}; step 2: P={sofa} I={chair, sofa}
        let gp = steps(&[&["chair", "table"], &["couch"]]);
        let gi = steps(&[&["chair"], &["chair", "sofa"]]);
        let r = compute(BoundKind::Paper, &gp, &gi);
        assert_eq!((r.n, r.m), (2, 3));
        // T x O = 6 pairs: (1,chair)=11 (1,table)=10 (1,sofa)=00 (2,chair)=01
        // (2,table)=00 (2,sofa)=11
        assert_eq!(r.q, [[2.0 / 6.0, 1.0 / 6.0], [1.0 / 6.0, 2.0 / 6.0]]);
        // One pair: perceived share nothing (0), imagined share chair (1).
        assert_eq!(r.p, [[0.0, 1.0], [0.0, 0.0]]);
        let psi_a = ((2.0f64 / 6.0 * 2.0 / 6.0).sqrt() - (1.0f64 / 36.0).sqrt()).powi(2);
        assert!(close(r.psi_a, psi_a));
        assert!(close(r.psi_u, 0.0));
        let exponent = 2.0 * 2f64.ln() - 2.0 * 3.0 * psi_a - 0.0;
        assert!(close(r.exponent, exponent));
        assert!(close(r.bound, exponent.exp().min(1.0)));
        assert!(close(r.confidence, 1.0 - r.bound));
        // exp(2 ln 2 - 6/36) > 1: no confidence yet.
        assert_eq!(r.confidence, 0.0);
    }

    #[test]
    fn identical_rich_histories_are_confident() {
        let labels = [
            "chair", "table", "sofa", "lamp", "bed", "sink", "tv", "plant",
        ];
        let gp: Vec<Vec<&str>> = (0..12)
            .map(|t| vec![labels[t % 8], labels[(t + 1) % 8], labels[(t + 3) % 8]])
            .collect();
        let r = compute(BoundKind::Paper, &gp, &gp);
        assert!(r.confidence > 0.99, "{r:?}");
        assert_eq!(r.q[1][0] + r.q[0][1], 0.0);
    }

    #[test]
    fn disjoint_and_anti_correlated_histories_have_no_confidence() {
        let names = [
            "chair", "table", "sofa", "lamp", "bed", "sink", "tv", "plant", "rug", "vase",
        ];
        let others = [
            "oven", "desk", "stool", "piano", "clock", "mirror", "towel", "bench", "shelf", "fan",
        ];
        let gp: Vec<Vec<&str>> = names.iter().map(|n| vec![*n]).collect();
        let gi: Vec<Vec<&str>> = others.iter().map(|n| vec![*n]).collect();
        let r = compute(BoundKind::Paper, &gp, &gi);
        assert_eq!(r.q[1][1], 0.0);
        assert_eq!(r.psi_a, 0.0);
        assert_eq!(r.confidence, 0.0);

        // Anti-correlated: at step t the planner imagines exactly the one object that is
        // not perceived.
        let all = ["chair", "table", "sofa", "lamp", "bed", "sink"];
        let gp: Vec<Vec<&str>> = (0..6)
            .map(|t| all.iter().copied().filter(|o| *o != all[t]).collect())
            .collect();
        let gi: Vec<Vec<&str>> = (0..6).map(|t| vec![all[t]]).collect();
        let r = compute(BoundKind::Paper, &gp, &gi);
        assert_eq!((r.q[1][1], r.q[0][0]), (0.0, 0.0));
        assert_eq!(r.p[1][0], 1.0);
        assert_eq!(r.psi_a, 0.0);
        assert_eq!(r.confidence, 0.0);
    }

    #[test]
    fn paper_bound_rewards_structure_without_agreement_and_psi_bound_does_not() {
        // Perceived and imagined never agree on an object, but both repeat with period 2.
        let gp: Vec<Vec<&str>> = (0..10)
            .map(|t| {
                if t % 2 == 0 {
                    vec!["chair", "table"]
                } else {
                    vec!["sofa", "lamp"]
                }
            })
            .collect();
        let gi: Vec<Vec<&str>> = (0..10)
            .map(|t| {
                if t % 2 == 0 {
                    vec!["sofa", "lamp"]
                } else {
                    vec!["chair", "table"]
                }
            })
            .collect();
        let paper = compute(BoundKind::Paper, &gp, &gi);
        let ours = compute(BoundKind::Psi, &gp, &gi);
        assert_eq!(paper.psi_a, 0.0);
        assert!(paper.confidence > 0.5, "{paper:?}");
        assert_eq!(ours.confidence, 0.0, "{ours:?}");
    }

    #[test]
    fn edge_cases_n1_and_m0() {
        let r = compute::<&str>(BoundKind::Paper, &[vec![]], &[vec![]]);
        assert_eq!((r.n, r.m), (1, 0));
        assert_eq!(r.q, [[0.0; 2]; 2]);
        assert_eq!(r.exponent, 0.0);
        assert_eq!(r.confidence, 0.0);
        let r = compute(BoundKind::Paper, &[vec!["chair"]], &[vec!["chair"]]);
        assert_eq!((r.n, r.m), (1, 1));
        assert_eq!(r.q, [[0.0, 0.0], [0.0, 1.0]]);
        assert_eq!(r.psi_a, 0.0, "no shared non-edge, so no evidence");
        assert_eq!(r.confidence, 0.0);
        let r = compute::<&str>(BoundKind::Paper, &[], &[]);
        assert_eq!((r.n, r.bound, r.confidence), (0, 1.0, 0.0));
    }

    #[test]
    fn incremental_matches_reference_on_a_small_case() {
        let gp = steps(&[&["chair", "table"], &["couch"], &["chair", "tv"], &[]]);
        let gi = steps(&[&["chair"], &["chair", "sofa"], &["tv"], &["tv", "lamp"]]);
        let mut b = Bridge::new(BoundKind::Psi);
        for t in 0..gp.len() {
            let inc = b.push(gp[t].iter().copied(), gi[t].iter().copied());
            let full = compute(BoundKind::Psi, &gp[..=t], &gi[..=t]);
            assert_eq!(inc, full, "step {t}");
        }
    }
}
