//! Exact Voronoi cells (`covgrid::voronoi`) against brute force: every site's convex cell
//! equals the box clipped against every other site, and clipped cells of a non-convex
//! domain have its area and the brute-force moments.

mod common;

use common::polygon::same_polygon;

use covgrid::geometry::{self, HalfPlane, Moments};
use covgrid::rng::SplitMix64;
use covgrid::voronoi::{cells, convex_cells};
use glam::DVec2;

/// The axis-aligned box `[lo, hi]`, counter-clockwise.
fn box_polygon(lo: DVec2, hi: DVec2) -> Vec<DVec2> {
    vec![lo, DVec2::new(hi.x, lo.y), hi, DVec2::new(lo.x, hi.y)]
}

/// The convex cell by brute force: the box clipped against every other site, in
/// index order.
fn brute(boundary: &[DVec2], sites: &[DVec2], i: usize) -> Vec<DVec2> {
    let (lo, hi) = geometry::bounding_box(boundary);
    if sites[..i].contains(&sites[i]) {
        return Vec::new();
    }
    geometry::clip_all(
        &box_polygon(lo, hi),
        sites
            .iter()
            .enumerate()
            .filter(|&(j, &q)| j != i && q != sites[i])
            .map(|(_, &q)| HalfPlane::nearer(sites[i], q)),
    )
}

fn random_sites(n: usize, seed: u64, lo: DVec2, hi: DVec2) -> Vec<DVec2> {
    let mut rng = SplitMix64::new(seed);
    (0..n)
        .map(|_| lo + (hi - lo) * DVec2::new(rng.next_f64(), rng.next_f64()))
        .collect()
}

#[test]
fn cells_equal_brute_force_clipping() {
    let boundary = box_polygon(DVec2::new(-1.0, 2.0), DVec2::new(3.0, 4.5));
    for (n, seed) in [(1, 1), (2, 2), (7, 3), (60, 4), (400, 5)] {
        let mut sites = random_sites(n, seed, DVec2::new(-1.0, 2.0), DVec2::new(3.0, 4.5));
        if n > 7 {
            // Clustered sites and a coincident pair.
            sites[3] = sites[1];
            for s in sites.iter_mut().take(n / 2).skip(10) {
                *s = DVec2::new(-0.9, 2.1) + (*s - DVec2::new(-1.0, 2.0)) * 0.01;
            }
        }
        let fast = convex_cells(&boundary, &sites);
        let mut area = 0.0;
        for (i, cell) in fast.iter().enumerate() {
            let reference = brute(&boundary, &sites, i);
            assert!(
                same_polygon(cell, &reference, 1e-9).is_ok(),
                "n {n}, cell {i}: {cell:?} vs {reference:?}"
            );
            area += geometry::signed_area(cell);
        }
        assert!((area - 10.0).abs() < 1e-9, "cells tile the box: {area}");
        if n > 7 {
            assert!(fast[3].is_empty() && !fast[1].is_empty());
        }
    }
}

#[test]
fn the_comparator_tells_polygons_apart() {
    let square = box_polygon(DVec2::ZERO, DVec2::ONE);
    let mut rotated = square.clone();
    rotated.rotate_left(1);
    assert!(same_polygon(&square, &rotated, 1e-9).is_ok());
    let mut moved = square.clone();
    moved[2].x += 1e-8;
    assert!(same_polygon(&square, &moved, 1e-9).is_err());
    assert!(same_polygon(&square, &square[..3], 1e-9).is_err());
    let mut reversed = square.clone();
    reversed.reverse();
    assert!(same_polygon(&square, &reversed, 1e-9).is_err());
    // A vertex in the middle of an edge bounds the same region; one 1e-8 off it does
    // not.
    let mut straight = square.clone();
    straight.insert(1, DVec2::new(0.5, 0.0));
    assert!(same_polygon(&square, &straight, 1e-9).is_ok());
    straight[1].y -= 1e-8;
    assert!(same_polygon(&square, &straight, 1e-9).is_err());
}

#[test]
fn clipped_cells_of_a_non_convex_domain_have_its_area() {
    // An L shape: the cells' areas add up to the domain's, each cell's moments are
    // those of the brute-force clip of the domain.
    let l = vec![
        DVec2::new(0.0, 0.0),
        DVec2::new(2.0, 0.0),
        DVec2::new(2.0, 1.0),
        DVec2::new(1.0, 1.0),
        DVec2::new(1.0, 2.0),
        DVec2::new(0.0, 2.0),
    ];
    let mut sites = random_sites(200, 9, DVec2::ZERO, DVec2::splat(2.0));
    sites.retain(|&p| geometry::contains(&l, p));
    let cells = cells(&l, &sites);
    let total: f64 = cells.iter().map(|c| geometry::signed_area(c)).sum();
    assert!((total - 3.0).abs() < 1e-9, "{total}");
    for (i, cell) in cells.iter().enumerate() {
        let halves = sites
            .iter()
            .enumerate()
            .filter(|&(j, _)| j != i)
            .map(|(_, &q)| HalfPlane::nearer(sites[i], q));
        let reference = Moments::of_polygon(&geometry::clip_all(&l, halves), DVec2::ZERO);
        let m = Moments::of_polygon(cell, DVec2::ZERO);
        assert!((m.area - reference.area).abs() < 1e-12, "cell {i}");
        assert!((m.first - reference.first).length() < 1e-12, "cell {i}");
    }
}

#[test]
fn sites_on_a_line_and_one_site() {
    let boundary = box_polygon(DVec2::ZERO, DVec2::new(4.0, 1.0));
    let sites: Vec<DVec2> = (0..4).map(|k| DVec2::new(k as f64 + 0.5, 0.5)).collect();
    let c = cells(&boundary, &sites);
    for (k, cell) in c.iter().enumerate() {
        let want = box_polygon(DVec2::new(k as f64, 0.0), DVec2::new(k as f64 + 1.0, 1.0));
        assert!(same_polygon(cell, &want, 1e-12).is_ok(), "{k}: {cell:?}");
    }
    let one = cells(&boundary, &sites[..1]);
    assert!(same_polygon(&one[0], &boundary, 0.0).is_ok());
    assert!(cells(&boundary, &[]).is_empty());
}
