//! Voronoi neighbours from the owner grid: i and j are neighbours when a cell of i shares
//! an edge with a cell of j (REFERENCE.md).

use crate::shader_data::OUTSIDE;

/// Sorted neighbour lists of `n` vehicles from a `width`-wide owner grid.
pub fn neighbors(owners: &[u32], width: usize, n: usize) -> Vec<Vec<u32>> {
    let mut pairs: Vec<(u32, u32)> = Vec::new();
    let mut link = |a: u32, b: u32| {
        if a != b && (a as usize) < n && (b as usize) < n {
            pairs.push((a, b));
            pairs.push((b, a));
        }
    };
    for (k, &o) in owners.iter().enumerate() {
        if o == OUTSIDE {
            continue;
        }
        if (k + 1) % width != 0 {
            link(o, owners[k + 1]);
        }
        if k + width < owners.len() {
            link(o, owners[k + width]);
        }
    }
    pairs.sort_unstable();
    pairs.dedup();
    let mut lists = vec![Vec::new(); n];
    for (a, b) in pairs {
        lists[a as usize].push(b);
    }
    lists
}

#[cfg(test)]
mod tests {
    #[test]
    fn edge_sharing_cells_make_neighbours_and_corners_do_not() {
        use crate::shader_data::OUTSIDE as X;
        // 0 0 1
        // 2 X 1
        // 2 3 3   (row-major, top row first here; orientation does not matter)
        let owners = [0, 0, 1, 2, X, 1, 2, 3, 3];
        let lists = super::neighbors(&owners, 3, 4);
        assert_eq!(lists, vec![vec![1, 2], vec![0, 3], vec![0, 3], vec![1, 2]]);
    }
}
