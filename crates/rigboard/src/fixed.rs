//! A list of at most `N` items in insertion order, in place (no allocation).

#[derive(Debug, Clone, Copy)]
pub struct FixedList<T: Copy, const N: usize> {
    items: [Option<T>; N],
    len: usize,
}

impl<T: Copy, const N: usize> Default for FixedList<T, N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Copy, const N: usize> FixedList<T, N> {
    pub const fn new() -> Self {
        Self {
            items: [None; N],
            len: 0,
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn is_full(&self) -> bool {
        self.len >= N
    }

    pub fn clear(&mut self) {
        self.items = [None; N];
        self.len = 0;
    }

    /// Append; gives the item back when the list is full.
    pub fn push(&mut self, item: T) -> Result<(), T> {
        if self.len >= N {
            return Err(item);
        }
        self.items[self.len] = Some(item);
        self.len += 1;
        Ok(())
    }

    pub fn get(&self, i: usize) -> Option<T> {
        if i < self.len {
            self.items[i]
        } else {
            None
        }
    }

    pub fn first(&self) -> Option<T> {
        self.get(0)
    }

    pub fn last(&self) -> Option<T> {
        self.len.checked_sub(1).and_then(|i| self.get(i))
    }

    /// Remove and return the first item.
    pub fn pop_front(&mut self) -> Option<T> {
        let first = self.first()?;
        self.items.copy_within(1..self.len, 0);
        self.len -= 1;
        self.items[self.len] = None;
        Some(first)
    }

    /// Keep only the items `keep` says yes to, in order.
    pub fn retain(&mut self, mut keep: impl FnMut(&T) -> bool) {
        let mut kept = 0;
        for i in 0..self.len {
            if let Some(item) = self.items[i] {
                if keep(&item) {
                    self.items[kept] = Some(item);
                    kept += 1;
                }
            }
        }
        for slot in &mut self.items[kept..self.len] {
            *slot = None;
        }
        self.len = kept;
    }

    pub fn iter(&self) -> impl Iterator<Item = T> + '_ {
        self.items[..self.len].iter().flatten().copied()
    }
}

#[cfg(test)]
mod tests {
    use super::FixedList;

    #[test]
    fn push_pop_retain_keep_order_and_capacity() {
        let mut l: FixedList<u32, 3> = FixedList::new();
        assert_eq!(l.push(1), Ok(()));
        assert_eq!(l.push(2), Ok(()));
        assert_eq!(l.push(3), Ok(()));
        assert_eq!(l.push(4), Err(4));
        assert_eq!(l.pop_front(), Some(1));
        assert_eq!(l.push(5), Ok(()));
        l.retain(|x| *x != 3);
        let mut out = [0u32; 3];
        for (o, x) in out.iter_mut().zip(l.iter()) {
            *o = x;
        }
        assert_eq!((l.len(), out), (2, [2, 5, 0]));
        assert_eq!(l.last(), Some(5));
        l.clear();
        assert!(l.is_empty() && l.first().is_none());
    }
}
