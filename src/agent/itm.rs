//! Instantaneous Topological Map (ITM; Jockusch & Ritter 1999), the self-organising network
//! that partitions ICAC's state space into local regions (paper Sec. 3). Made for strongly
//! correlated inputs (trajectories): nodes are inserted at the input itself and edges follow
//! the Thales-sphere (Delaunay-like) rule rather than ages.
//!
//! Every node carries a payload `T` (ICAC: a forward model and its error history). Node ids
//! ([`NodeId`]) are stable slot indices: removing a node frees its slot (and drops its
//! payload), other nodes keep their ids; a freed slot may be reused by a later insertion.
//! So per-node data can never become attached to the wrong node.
//!
//! One update with input `x` (Jockusch & Ritter 1999, Sec. 2):
//! 1. matching: winner `n` and second `s` (nearest and second-nearest weight vectors);
//! 2. reference vector adaptation: `w_n += eps (x - w_n)`;
//! 3. edge adaptation: connect `n-s`; for each other neighbour `m` of `n`, drop edge `n-m` if
//!    `s` lies inside the Thales sphere over `n` and `m`, `(w_n - w_s).(w_m - w_s) < 0`;
//!    drop every such `m` left without edges;
//! 4. node adaptation: if `x` is outside the Thales sphere over `n` and `s`,
//!    `(w_n - x).(w_s - x) > 0`, and `|x - w_n| > e_max`, insert a node at `x` connected to
//!    `n` (payload spawned from `n`'s); if `|w_n - w_s| < e_max / 2`, remove `s`.
//!
//! Start-up: the first input creates the first node; while there is a single node, an input
//! farther than `e_max` from it creates a second node connected to it (step 4 without the
//! Thales condition, which needs `s`).

use serde::{Deserialize, Serialize};

use super::cacla::require;
use super::checkpoint::f32_blob;
use super::mlp::dist2;

/// Stable node identifier (slot index).
pub type NodeId = u32;

/// ITM hyper-parameters.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ItmConfig {
    /// Desired node spacing (maximal quantisation error) in state units. Default 2.0: the
    /// state is 16 unit-variance slow features of a 3-DoF arm, i.e. a 3-D manifold in R^16;
    /// a +-10 degree step moves it by roughly 0.5-1 (the slowest features span about +-1.7
    /// over a joint's range, faster ones change proportionally faster), and the ITM wants
    /// `e_max` a few input steps so that trajectories do not insert a node per step. Measured
    /// on a simulated arm (16 features `sqrt(2) cos(f_k . q + phi_k)` of the 3 joint angles,
    /// random +-10 degree steps, mean state step 0.77): e_max 2.0 gives ~100 nodes after 10k
    /// steps and ~150 after 100k (1.5: 280/370; 1.0: 760/1200), i.e. a few hundred
    /// transitions per node to train its forward model within the paper's 1000 episodes.
    pub e_max: f32,
    /// Winner adaptation rate `eps` in `w_n += eps (x - w_n)`. Default 0.05: the ITM inserts
    /// nodes at the input and needs only a small drift (Jockusch & Ritter 1999 use small
    /// values; large ones drag nodes along correlated trajectories and destabilise the map).
    pub eps: f32,
    /// Upper bound on the number of nodes; insertion stops there. Default 10,000: a memory
    /// and time guard (winner search is linear in the node count) that the defaults above
    /// should never reach.
    pub max_nodes: usize,
}

impl Default for ItmConfig {
    fn default() -> Self {
        ItmConfig {
            e_max: 2.0,
            eps: 0.05,
            max_nodes: 10_000,
        }
    }
}

/// Most ITM nodes (each holds a forward model in ICAC); the default is 10,000.
pub const MAX_NODES: usize = 1_000_000;

impl ItmConfig {
    /// Checks every field; the message names the field, its value and the accepted range.
    pub fn validate(&self) -> Result<(), String> {
        require(
            self.e_max.is_finite() && self.e_max > 0.0,
            "e_max",
            self.e_max,
            "a number > 0",
        )?;
        require(
            (0.0..=1.0).contains(&self.eps),
            "eps",
            self.eps,
            "a number in [0, 1]",
        )?;
        require(
            (2..=MAX_NODES).contains(&self.max_nodes),
            "max_nodes",
            self.max_nodes,
            &format!("an integer in [2, {MAX_NODES}]"),
        )
    }
}

/// What one [`Itm::update`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ItmStep {
    /// Best-matching node for the input.
    pub winner: NodeId,
    /// Second-best node (none while the map has a single node).
    pub second: Option<NodeId>,
    /// Distance from the input to the winner's weight vector *before* adaptation (the
    /// perception error); 0 when the input created the first node.
    pub winner_dist: f32,
    /// Node inserted at the input, if any.
    pub inserted: Option<NodeId>,
    /// Number of nodes removed.
    pub removed: usize,
}

/// An Instantaneous Topological Map over `dim`-dimensional inputs with per-node payload `T`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Itm<T> {
    config: ItmConfig,
    dim: usize,
    /// Weight vectors, `[slots x dim]` (dead slots keep stale values).
    #[serde(with = "f32_blob")]
    weights: Vec<f32>,
    /// Neighbour lists per slot (empty for dead slots).
    edges: Vec<Vec<NodeId>>,
    /// Payload per slot; `None` marks a dead slot.
    payload: Vec<Option<T>>,
    /// Dead slots available for reuse (LIFO).
    free: Vec<NodeId>,
    /// Number of live nodes.
    n_alive: usize,
    /// Scratch for the edge rule.
    #[serde(skip)]
    scratch: Vec<NodeId>,
}

impl<T> Itm<T> {
    /// An empty map for `dim`-dimensional inputs.
    pub fn new(dim: usize, config: &ItmConfig) -> Result<Self, String> {
        config.validate()?;
        require(dim >= 1, "state_dim", dim, "an integer >= 1")?;
        Ok(Itm {
            config: config.clone(),
            dim,
            weights: Vec::new(),
            edges: Vec::new(),
            payload: Vec::new(),
            free: Vec::new(),
            n_alive: 0,
            scratch: Vec::new(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ItmConfig {
        &self.config
    }

    /// Input width.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Number of live nodes.
    pub fn len(&self) -> usize {
        self.n_alive
    }

    /// Whether the map has no node.
    pub fn is_empty(&self) -> bool {
        self.n_alive == 0
    }

    /// Whether `id` is a live node.
    pub fn contains(&self, id: NodeId) -> bool {
        self.payload.get(id as usize).is_some_and(|p| p.is_some())
    }

    /// Ids of the live nodes, ascending.
    pub fn node_ids(&self) -> impl Iterator<Item = NodeId> + '_ {
        self.payload
            .iter()
            .enumerate()
            .filter(|(_, p)| p.is_some())
            .map(|(i, _)| i as NodeId)
    }

    /// Weight vector of node `id` (panics on a dead id).
    pub fn weight(&self, id: NodeId) -> &[f32] {
        assert!(self.contains(id), "ITM node {id} does not exist");
        let i = id as usize * self.dim;
        &self.weights[i..i + self.dim]
    }

    /// Neighbours of node `id` (empty for a dead id).
    pub fn neighbours(&self, id: NodeId) -> &[NodeId] {
        self.edges.get(id as usize).map_or(&[], |e| e.as_slice())
    }

    /// Number of edges.
    pub fn edge_count(&self) -> usize {
        self.edges.iter().map(|e| e.len()).sum::<usize>() / 2
    }

    /// Payload of node `id`.
    pub fn payload(&self, id: NodeId) -> Option<&T> {
        self.payload.get(id as usize).and_then(|p| p.as_ref())
    }

    /// Mutable payload of node `id`.
    pub fn payload_mut(&mut self, id: NodeId) -> Option<&mut T> {
        self.payload.get_mut(id as usize).and_then(|p| p.as_mut())
    }

    /// Nearest node and its distance (`None` for an empty map). Of nodes at the same distance
    /// the lowest id wins, so a map's answers never depend on rounding order.
    pub fn nearest(&self, x: &[f32]) -> Option<(NodeId, f32)> {
        let (n, d2, _, _) = self.nearest_two(x)?;
        Some((n, d2.sqrt()))
    }

    /// Nearest and second-nearest nodes with squared distances.
    fn nearest_two(&self, x: &[f32]) -> Option<(NodeId, f32, Option<NodeId>, f32)> {
        assert_eq!(x.len(), self.dim, "ITM input width");
        let (mut n, mut dn) = (None, f32::INFINITY);
        let (mut s, mut ds) = (None, f32::INFINITY);
        for (i, w) in self.weights.chunks_exact(self.dim).enumerate() {
            if self.payload[i].is_none() {
                continue;
            }
            let d = dist2(w, x);
            if d < dn {
                (s, ds) = (n, dn);
                (n, dn) = (Some(i as NodeId), d);
            } else if d < ds {
                (s, ds) = (Some(i as NodeId), d);
            }
        }
        n.map(|n| (n, dn, s, ds))
    }

    /// Adds an unconnected node at `w` (map construction by hand, tests); returns its id.
    pub fn add_node(&mut self, w: &[f32], payload: T) -> NodeId {
        assert_eq!(w.len(), self.dim, "ITM weight width");
        self.n_alive += 1;
        if let Some(id) = self.free.pop() {
            let i = id as usize;
            self.weights[i * self.dim..(i + 1) * self.dim].copy_from_slice(w);
            self.edges[i].clear();
            self.payload[i] = Some(payload);
            id
        } else {
            self.weights.extend_from_slice(w);
            self.edges.push(Vec::new());
            self.payload.push(Some(payload));
            (self.payload.len() - 1) as NodeId
        }
    }

    /// Connects `a` and `b` (no-op if already connected or `a == b`).
    pub fn connect(&mut self, a: NodeId, b: NodeId) {
        assert!(
            self.contains(a) && self.contains(b),
            "ITM connect: dead node"
        );
        if a == b || self.edges[a as usize].contains(&b) {
            return;
        }
        self.edges[a as usize].push(b);
        self.edges[b as usize].push(a);
    }

    /// Removes the edge `a-b` if present.
    pub fn disconnect(&mut self, a: NodeId, b: NodeId) {
        if let Some(e) = self.edges.get_mut(a as usize) {
            e.retain(|&m| m != b);
        }
        if let Some(e) = self.edges.get_mut(b as usize) {
            e.retain(|&m| m != a);
        }
    }

    /// Removes node `id`, its edges and its payload; its id becomes free.
    pub fn remove_node(&mut self, id: NodeId) {
        if !self.contains(id) {
            return;
        }
        let nb = std::mem::take(&mut self.edges[id as usize]);
        for &m in &nb {
            self.edges[m as usize].retain(|&k| k != id);
        }
        // keep the (now empty) allocation for reuse
        self.edges[id as usize] = nb;
        self.edges[id as usize].clear();
        self.payload[id as usize] = None;
        self.free.push(id);
        self.n_alive -= 1;
    }

    /// `(a - c).(b - c)` for nodes/points given as slices.
    fn thales(a: &[f32], b: &[f32], c: &[f32]) -> f32 {
        let mut acc = 0.0;
        for k in 0..a.len() {
            acc += (a[k] - c[k]) * (b[k] - c[k]);
        }
        acc
    }

    /// One ITM update with input `x` (see the module docs). `init` makes the first node's
    /// payload; `spawn` makes an inserted node's payload from the winner's.
    pub fn update(
        &mut self,
        x: &[f32],
        init: impl FnOnce() -> T,
        mut spawn: impl FnMut(&T) -> T,
    ) -> ItmStep {
        let d = self.dim;
        let Some((n, dn2, s, _)) = self.nearest_two(x) else {
            let id = self.add_node(x, init());
            return ItmStep {
                winner: id,
                second: None,
                winner_dist: 0.0,
                inserted: Some(id),
                removed: 0,
            };
        };
        let (ni, e_max) = (n as usize, self.config.e_max);
        // Reference vector adaptation, Jockusch & Ritter 1999: w_n += eps (x - w_n).
        let eps = self.config.eps;
        for (w, &xi) in self.weights[ni * d..(ni + 1) * d].iter_mut().zip(x) {
            *w += eps * (xi - *w);
        }
        let mut removed = 0;
        let mut inserted = None;
        let far = dist2(&self.weights[ni * d..(ni + 1) * d], x) > e_max * e_max;
        let can_insert = self.n_alive < self.config.max_nodes;
        match s {
            None => {
                if far && can_insert {
                    let payload = spawn(self.payload[ni].as_ref().expect("live winner"));
                    let y = self.add_node(x, payload);
                    self.connect(n, y);
                    inserted = Some(y);
                }
            }
            Some(s) => {
                let si = s as usize;
                // Edge adaptation (i): connect winner and second.
                self.connect(n, s);
                // Edge adaptation (ii), ITM edge rule (Jockusch & Ritter 1999): drop n-m when
                // s lies inside the Thales sphere over n and m: (w_n - w_s).(w_m - w_s) < 0.
                let mut nb = std::mem::take(&mut self.scratch);
                nb.clear();
                nb.extend_from_slice(&self.edges[ni]);
                for &m in &nb {
                    if m == s {
                        continue;
                    }
                    let mi = m as usize;
                    let t = Self::thales(
                        &self.weights[ni * d..(ni + 1) * d],
                        &self.weights[mi * d..(mi + 1) * d],
                        &self.weights[si * d..(si + 1) * d],
                    );
                    if t < 0.0 {
                        self.disconnect(n, m);
                        if self.edges[mi].is_empty() {
                            self.remove_node(m);
                            removed += 1;
                        }
                    }
                }
                self.scratch = nb;
                // Node adaptation (i), Jockusch & Ritter 1999: new node at x when x is outside
                // the Thales sphere over n and s, (w_n - x).(w_s - x) > 0, and |x - w_n| > e_max.
                let outside = Self::thales(
                    &self.weights[ni * d..(ni + 1) * d],
                    &self.weights[si * d..(si + 1) * d],
                    x,
                ) > 0.0;
                if outside && far && can_insert {
                    let payload = spawn(self.payload[ni].as_ref().expect("live winner"));
                    let y = self.add_node(x, payload);
                    self.connect(n, y);
                    inserted = Some(y);
                }
                // Node adaptation (ii): remove s when |w_n - w_s| < e_max / 2.
                let ws = &self.weights[si * d..(si + 1) * d];
                if dist2(&self.weights[ni * d..(ni + 1) * d], ws) < 0.25 * e_max * e_max {
                    self.remove_node(s);
                    removed += 1;
                }
            }
        }
        ItmStep {
            winner: n,
            second: s,
            winner_dist: dn2.sqrt(),
            inserted,
            removed,
        }
    }
}
