//! A static density that is not uniform, under f = x²: each vehicle's sums by Green's
//! theorem over its Voronoi cell clipped to the domain (`green.rs`), every Voronoi edge
//! between two cells that lie wholly inside the domain walked once for both.
//!
//! # Why one walk serves both vehicles
//! Green's theorem along a row is taken from the row's start (`green.rs`: `G_m(x, y) =
//! ∫_0^x φ̃ (s − o_x)^m ds`), the same lower bound for every polygon, so an edge's boundary
//! integrals ([`green::Sums`]) depend on the edge and the origin `o` only: walked the
//! other way they are the negatives, and moved to another origin they are a few
//! multiply-adds of themselves ([`green::shifted`]). The edge between `v` and `u` is
//! walked by the lower index, about its own position, and the other takes the negatives
//! moved to its position.
//!
//! # How
//! 1. Per vehicle in bucket order (`clipped::for_each_cell`): its Voronoi cell with each
//!    edge's neighbour and its cell count. A cell the domain holds wholly, with no domain
//!    edge near it ([`Domain::holds`]), is kept for the edges, and so is every cell
//!    clipped to the grid when the domain is the grid's rectangle ([`Domain::is_grid`]; the
//!    edges along the grid's sides have no neighbour and are walked alone); any other
//!    vehicle's sums are its clipped polygon's, walked alone (`RowSums::moments`).
//! 2. Per kept vehicle `v`, each edge labelled `u`: shared when `u`'s cell is kept too and
//!    each cell has exactly one edge labelled with the other. `v` walks its own edges but
//!    the shared ones of a lower-index neighbour, whose edge it takes as that neighbour
//!    computed it (the same geometric segment; the two cells' clips round its end points
//!    differently). Where two consecutive edges' end points so differ, the segment
//!    between them is walked too, so that `v`'s boundary stays closed and nothing
//!    depends on how far apart they are.
//! 3. Per kept vehicle: its own edges' sums, the borrowed ones negated and moved to its
//!    position, and the closing segments', added in edge order: the same bits for any
//!    thread count.
//!
//! Every prefix is taken from the row's start, so its terms grow with the column: at
//! 1024² the sums' rounding is about 1e-12 of their size, against about 1e-13 with a
//! prefix from the polygon's own left edge.

use glam::DVec2;
use rayon::prelude::*;
use smallvec::SmallVec;

use crate::geometry::{signed_area, Moments};
use crate::grid::LatticePoint;

use super::clipped::{self, Domain};
use super::green::{self, RowSums, Sums};
use super::owned::Inside;
use super::split::{Buckets, BOX_SIDE};

/// Vertices and edges of one cell held inline (a random vehicle's Voronoi cell has about
/// six, clipped to the grid a few more), so that step 1 and 2 allocate nothing per
/// vehicle but for the rare larger cell.
const INLINE: usize = 12;

/// A vehicle after step 1: its sums, or its cell kept for the shared edges.
// The kept cell is inline on purpose (no allocation per vehicle); most vehicles are kept.
#[allow(clippy::large_enum_variant)]
enum Found {
    Done(Moments),
    Kept {
        cell: SmallVec<[DVec2; INLINE]>,
        labels: SmallVec<[u32; INLINE]>,
    },
}

/// How a kept cell's edge is walked.
#[derive(Clone, Copy)]
enum Edge {
    /// By this vehicle (its sums about the vehicle's position).
    Own,
    /// By the lower-index neighbour at `slot` (its index in bucket order), edge `k` of its
    /// cell.
    Borrowed { slot: u32, k: u32 },
}

/// A kept vehicle after step 2: how each of its edges is walked, the sums of those it
/// walks itself (zero for the borrowed ones) and of its closing segments.
type Walked = Option<(SmallVec<[Edge; INLINE]>, SmallVec<[Sums; INLINE]>, Sums)>;

/// Each vehicle's moments (cell units, about the vehicle) of `∬ φ̃ g` over its Voronoi cell
/// clipped to `domain`, and with `inside` its count of owned centres (as
/// [`clipped::vehicle_integrals`]); zero for a vehicle at the same lattice point as a
/// lower index (`alive`). Also returns how many edges were borrowed (walked once for
/// both vehicles).
pub fn vehicle_moments(
    domain: &Domain,
    rows: &RowSums,
    lattice: &[LatticePoint],
    alive: &[bool],
    buckets: &Buckets,
    inside: Option<&Inside>,
) -> (Vec<Moments>, Vec<u32>, usize) {
    let order = buckets.members();
    // 1. The cells.
    let found = clipped::for_each_cell(domain, lattice, buckets, inside, |c| {
        if domain.is_grid() && c.clipped.len() >= 3 && signed_area(c.clipped) > 0.0 {
            Found::Kept {
                cell: c.clipped.into(),
                labels: c.clipped_labels.into(),
            }
        } else if domain.holds(c.cell) {
            Found::Kept {
                cell: c.cell.into(),
                labels: c.labels.into(),
            }
        } else {
            let o = c.o;
            Found::Done(
                domain.integrate(c.clipped, c.halves, c.scratch, |poly| rows.moments(poly, o)),
            )
        }
    });
    let mut slot = vec![u32::MAX; lattice.len()];
    for (i, (&v, (f, _))) in order.iter().zip(&found).enumerate() {
        if matches!(f, Found::Kept { .. }) {
            slot[v as usize] = i as u32;
        }
    }
    let kept = |i: usize| match &found[i].0 {
        Found::Kept { cell, labels } => Some((cell.as_slice(), labels.as_slice())),
        Found::Done(_) => None,
    };
    // 2. The edges each kept vehicle walks, and its closing segments.
    let walked: Vec<Walked> = (0..order.len())
        .into_par_iter()
        .map(|i| {
            let (cell, labels) = kept(i)?;
            let v = order[i];
            let o = super::split::cell_point(lattice[v as usize]);
            let n = cell.len();
            let once = |u: u32| labels.iter().filter(|&&l| l == u).count() == 1;
            let mut edges = SmallVec::with_capacity(n);
            let mut sums = SmallVec::with_capacity(n);
            let mut ends: SmallVec<[(DVec2, DVec2); INLINE]> = SmallVec::with_capacity(n);
            for (k, &u) in labels.iter().enumerate() {
                let borrowed = (u != BOX_SIDE && u < v && slot[u as usize] != u32::MAX)
                    .then(|| {
                        let j = slot[u as usize] as usize;
                        let (other, theirs) = kept(j)?;
                        let mut at = theirs.iter().enumerate().filter(|&(_, &l)| l == v);
                        match (at.next(), at.next()) {
                            (Some((m, _)), None) if once(u) => Some((j, m, other)),
                            _ => None,
                        }
                    })
                    .flatten();
                match borrowed {
                    Some((j, m, other)) => {
                        edges.push(Edge::Borrowed {
                            slot: j as u32,
                            k: m as u32,
                        });
                        sums.push([0.0; 5]);
                        ends.push((other[(m + 1) % other.len()], other[m]));
                    }
                    None => {
                        let (a, b) = (cell[k], cell[(k + 1) % n]);
                        edges.push(Edge::Own);
                        sums.push(rows.sums(&[a, b], false, o));
                        ends.push((a, b));
                    }
                }
            }
            let mut closing = [0.0; 5];
            for k in 0..n {
                let (end, start) = (ends[k].1, ends[(k + 1) % n].0);
                if end != start {
                    let s = rows.sums(&[end, start], false, o);
                    for (c, s) in closing.iter_mut().zip(s) {
                        *c += s;
                    }
                }
            }
            Some((edges, sums, closing))
        })
        .collect();
    // 3. Each kept vehicle's sums, in edge order.
    let totals: Vec<Option<Moments>> = (0..order.len())
        .into_par_iter()
        .map(|i| {
            let (edges, sums, closing) = walked[i].as_ref()?;
            let o = super::split::cell_point(lattice[order[i] as usize]);
            let mut total = [0.0; 5];
            for (edge, own) in edges.iter().zip(sums) {
                let s = match *edge {
                    Edge::Own => *own,
                    Edge::Borrowed { slot, k } => {
                        let theirs = walked[slot as usize]
                            .as_ref()
                            .map_or([0.0; 5], |w| w.1[k as usize]);
                        let at = super::split::cell_point(lattice[order[slot as usize] as usize]);
                        green::shifted(&theirs, o - at).map(|x| -x)
                    }
                };
                for (t, s) in total.iter_mut().zip(s) {
                    *t += s;
                }
            }
            for (t, s) in total.iter_mut().zip(closing) {
                *t += s;
            }
            Some(green::moments_of(&total))
        })
        .collect();
    let borrowed = walked
        .iter()
        .flatten()
        .flat_map(|(edges, _, _)| edges)
        .filter(|e| matches!(e, Edge::Borrowed { .. }))
        .count();
    let mut moments = vec![Moments::default(); lattice.len()];
    let mut counts = vec![0; if inside.is_some() { lattice.len() } else { 0 }];
    for (i, (&v, (f, cells))) in order.iter().zip(found).enumerate() {
        debug_assert!(alive[v as usize]);
        moments[v as usize] = match f {
            Found::Done(m) => m,
            Found::Kept { .. } => totals[i].unwrap_or_default(),
        };
        if let Some(c) = counts.get_mut(v as usize) {
            *c = cells;
        }
    }
    (moments, counts, borrowed)
}
