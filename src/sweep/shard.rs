//! `--shard K/N`: which runs of a sweep one process takes (SLURM array tasks, Kubernetes
//! indexed jobs, GNU parallel).

/// Which runs shard `k` of `n` takes: those with `index % n == k`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub k: usize,
    pub n: usize,
}

impl Shard {
    /// Parses `K/N` with `0 <= K < N`.
    pub fn parse(text: &str) -> Result<Shard, String> {
        let (k, n) = text
            .split_once('/')
            .ok_or_else(|| format!("expected K/N (such as 0/4), found {text:?}"))?;
        let k: usize = k
            .trim()
            .parse()
            .map_err(|_| format!("K in K/N must be a whole number, found {k:?}"))?;
        let n: usize = n
            .trim()
            .parse()
            .map_err(|_| format!("N in K/N must be a whole number, found {n:?}"))?;
        if n == 0 || k >= n {
            return Err(format!("K/N needs 0 <= K < N, found {k}/{n}"));
        }
        Ok(Shard { k, n })
    }

    /// Whether run `index` is this shard's.
    pub fn takes(&self, index: usize) -> bool {
        index % self.n == self.k
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_parse() {
        assert_eq!(Shard::parse("1/3"), Ok(Shard { k: 1, n: 3 }));
        assert!(Shard::parse("3/3").is_err());
        assert!(Shard::parse("0/0").is_err());
        assert!(Shard::parse("1").is_err());
        assert!(Shard::parse("a/2").is_err());
        let s = Shard { k: 1, n: 3 };
        let taken: Vec<usize> = (0..8).filter(|&i| s.takes(i)).collect();
        assert_eq!(taken, vec![1, 4, 7]);
    }
}
