//! "Did you mean" suggestions for unknown class names, from an index built
//! once per taxonomy so a lookup never scans every class.
//!
//! The index is the lowercased local names, concatenated, with one sorted
//! entry per name: linear memory, no per-name allocation. Sorted byte
//! strings form an implicit trie (a prefix is a contiguous range, and the
//! names under it split into contiguous ranges by their next character), so
//! the edit-distance search walks that trie with a Levenshtein row and
//! abandons a branch as soon as no extension can come within the bound.
//! What it visits depends on the reference and its neighbourhood, not on
//! the number of classes; prefix matches are a binary search.

use super::ClassId;

/// Largest edit distance that still counts as a suggestion.
const MAX_EDITS: u8 = 2;
/// Band cells: distances for path lengths d-2 ..= d+2 of the reference.
const BAND: usize = 2 * MAX_EDITS as usize + 1;
/// Stands for "more than `MAX_EDITS`" in a band cell.
const FAR: u8 = MAX_EDITS + 1;

/// References longer than this (in bytes) get no suggestions: no name
/// within two edits of them is likely, and the search should stay cheap.
pub const MAX_SUGGEST_REFERENCE: usize = 1024;

#[derive(Debug, Clone, Copy)]
struct Entry {
    start: u32,
    end: u32,
    class: ClassId,
}

/// Sorted lowercased local names; see the module docs.
#[derive(Debug, Clone, Default)]
pub(super) struct NameIndex {
    text: String,
    entries: Vec<Entry>,
}

impl NameIndex {
    /// Indexes `(local name, a class with that name)` pairs; `original`
    /// gives back a class's local name for tie-breaks while sorting.
    pub(super) fn new<'a>(
        names: impl Iterator<Item = (&'a str, ClassId)>,
        original: impl Fn(ClassId) -> &'a str,
    ) -> NameIndex {
        let mut text = String::new();
        let mut entries = Vec::new();
        for (name, class) in names {
            let start = text.len();
            text.extend(name.chars().flat_map(char::to_lowercase));
            // Offsets are u32; past 4 GiB of names (far beyond any upload
            // limit) the remaining names are simply not suggested.
            let (Ok(s), Ok(e)) = (u32::try_from(start), u32::try_from(text.len())) else {
                text.truncate(start);
                break;
            };
            entries.push(Entry {
                start: s,
                end: e,
                class,
            });
        }
        let key = |e: &Entry| &text[e.start as usize..e.end as usize];
        entries.sort_unstable_by(|a, b| {
            key(a)
                .cmp(key(b))
                .then_with(|| original(a.class).cmp(original(b.class)))
        });
        text.shrink_to_fit();
        entries.shrink_to_fit();
        NameIndex { text, entries }
    }

    fn key(&self, e: &Entry) -> &str {
        &self.text[e.start as usize..e.end as usize]
    }

    /// Up to `max` classes whose lowercased local name is within two edits
    /// of `wanted` (already lowercased), closest first, then names starting
    /// with `wanted` (when it has at least 3 bytes). Equal scores keep the
    /// index order: case-insensitive name, then name.
    pub(super) fn suggest(&self, wanted: &str, max: usize) -> Vec<ClassId> {
        if wanted.is_empty() || max == 0 || wanted.len() > MAX_SUGGEST_REFERENCE {
            return Vec::new();
        }
        let query: Vec<char> = wanted.chars().collect();
        // Widen the bound only while too few names are found: everything
        // within `bound` is found, so once there are `max` of them no name
        // further away can rank higher, and the wide search (which visits
        // far more of the trie in a dense namespace) is skipped.
        let mut scored = Vec::new();
        for bound in 0..=MAX_EDITS {
            scored = self.within_edits(&query, bound);
            if scored.len() >= max {
                break;
            }
        }
        scored.sort_unstable_by_key(|&(score, i)| (score, i));
        let mut out: Vec<ClassId> = scored
            .iter()
            .take(max)
            .map(|&(_, i)| self.entries[i].class)
            .collect();
        if out.len() < max && wanted.len() >= 3 {
            let lo = self.entries.partition_point(|e| self.key(e) < wanted);
            let longer = self.entries[lo..]
                .iter()
                .take_while(|e| self.key(e).starts_with(wanted))
                // Up to two characters longer is within two edits: found above.
                .filter(|e| self.key(e).chars().count() > query.len() + MAX_EDITS as usize)
                .take(max - out.len())
                .map(|e| e.class);
            out.extend(longer);
        }
        out
    }

    /// (distance, entry index) of every name within `bound` (at most
    /// `MAX_EDITS`) edits of `query`.
    fn within_edits(&self, query: &[char], bound: u8) -> Vec<(u8, usize)> {
        struct Level {
            /// The names below this trie node: entries[cursor..hi] are the
            /// children not yet visited.
            cursor: usize,
            hi: usize,
            bytes: usize,
            chars: usize,
            band: [u8; BAND],
        }
        let m = query.len();
        let mut found = Vec::new();
        // Row of the empty path: distance j to the first j query characters.
        let mut root = [FAR; BAND];
        for (k, cell) in root.iter_mut().enumerate().skip(MAX_EDITS as usize) {
            let j = k - MAX_EDITS as usize;
            if j <= m {
                *cell = cell_value(j);
            }
        }
        let mut stack = vec![Level {
            cursor: 0,
            hi: self.entries.len(),
            bytes: 0,
            chars: 0,
            band: root,
        }];
        let mut first = true;
        while let Some(top) = stack.last_mut() {
            if first {
                // Names that end exactly here sort before their extensions.
                first = false;
                while top.cursor < top.hi
                    && self.entries[top.cursor].end - self.entries[top.cursor].start
                        == top.bytes as u32
                {
                    if let Some(d) = distance_at_end(&top.band, top.chars, m)
                        && d <= bound
                    {
                        found.push((d, top.cursor));
                    }
                    top.cursor += 1;
                }
            }
            if top.cursor >= top.hi {
                stack.pop();
                continue;
            }
            let e = self.entries[top.cursor];
            let rest = &self.text[e.start as usize + top.bytes..e.end as usize];
            let Some(ch) = rest.chars().next() else {
                top.cursor += 1;
                continue;
            };
            let mut buf = [0u8; 4];
            let step: &str = ch.encode_utf8(&mut buf);
            let (lo, hi, bytes) = (top.cursor, top.hi, top.bytes);
            let text = self.text.as_bytes();
            let step = step.as_bytes();
            let group_end = lo
                + self.entries[lo..hi].partition_point(|x| {
                    text[x.start as usize + bytes..x.end as usize].starts_with(step)
                });
            top.cursor = group_end;
            let band = next_band(&top.band, top.chars, query, ch);
            if band.iter().any(|&v| v <= bound) {
                let level = Level {
                    cursor: lo,
                    hi: group_end,
                    bytes: bytes + ch.len_utf8(),
                    chars: top.chars + 1,
                    band,
                };
                stack.push(level);
                first = true;
            }
        }
        found
    }
}

fn cell_value(v: usize) -> u8 {
    u8::try_from(v).map_or(FAR, |v| v.min(FAR))
}

/// The edit distance between the path (`d` characters) and the whole query
/// (`m` characters), if it is at most `MAX_EDITS`. Band cell k holds the
/// distance to the first d - MAX_EDITS + k query characters.
fn distance_at_end(band: &[u8; BAND], d: usize, m: usize) -> Option<u8> {
    let k = (m + MAX_EDITS as usize).checked_sub(d)?;
    band.get(k).copied().filter(|&v| v <= MAX_EDITS)
}

/// The band for the path extended by `ch` (now d + 1 characters long).
/// Cells outside the band are more than `MAX_EDITS` away (a distance is at
/// least the length difference), so they are `FAR`.
fn next_band(prev: &[u8; BAND], d: usize, query: &[char], ch: char) -> [u8; BAND] {
    let mut next = [FAR; BAND];
    let e = MAX_EDITS as usize;
    let d1 = d + 1;
    for k in 0..BAND {
        // Query prefix length j for this cell; skip cells before 0 or past m.
        let Some(j) = (d1 + k).checked_sub(e) else {
            continue;
        };
        if j > query.len() {
            continue;
        }
        let v = if j == 0 {
            cell_value(d1)
        } else {
            // prev cell k' holds query length d - e + k'.
            // Diagonal (j - 1) is prev k; above (j) is prev k + 1.
            let diagonal = prev[k].saturating_add(u8::from(query[j - 1] != ch));
            let above = prev.get(k + 1).copied().unwrap_or(FAR).saturating_add(1);
            let left = if k > 0 {
                next[k - 1].saturating_add(1)
            } else {
                FAR
            };
            diagonal.min(above).min(left)
        };
        next[k] = v.min(FAR);
    }
    next
}

#[cfg(test)]
mod tests {
    use super::*;

    fn index(names: &[&'static str]) -> (NameIndex, Vec<&'static str>) {
        let owned: Vec<&'static str> = names.to_vec();
        let lookup = owned.clone();
        let idx = NameIndex::new(
            owned.iter().enumerate().map(|(i, n)| (*n, ClassId::new(i))),
            move |c| lookup[c.index()],
        );
        (idx, owned)
    }

    fn names(idx: &NameIndex, all: &[&'static str], wanted: &str) -> Vec<&'static str> {
        idx.suggest(&wanted.to_lowercase(), 3)
            .into_iter()
            .map(|c| all[c.index()])
            .collect()
    }

    /// The definition the index must agree with: a scan of every name.
    fn scan(all: &[&'static str], wanted: &str, max: usize) -> Vec<&'static str> {
        let wanted = wanted.to_lowercase();
        let w: Vec<char> = wanted.chars().collect();
        let mut scored: Vec<(usize, String, &'static str)> = Vec::new();
        for &name in all {
            let lower = name.to_lowercase();
            let l: Vec<char> = lower.chars().collect();
            let score = match levenshtein(&l, &w) {
                d if d <= 2 => d,
                _ if wanted.len() >= 3 && lower.starts_with(&wanted) => 3,
                _ => continue,
            };
            scored.push((score, lower, name));
        }
        scored.sort();
        scored.into_iter().take(max).map(|x| x.2).collect()
    }

    fn levenshtein(a: &[char], b: &[char]) -> usize {
        let mut prev: Vec<usize> = (0..=b.len()).collect();
        for (i, ca) in a.iter().enumerate() {
            let mut cur = vec![i + 1; b.len() + 1];
            for (j, cb) in b.iter().enumerate() {
                cur[j + 1] = (prev[j] + usize::from(ca != cb))
                    .min(prev[j + 1] + 1)
                    .min(cur[j] + 1);
            }
            prev = cur;
        }
        prev[b.len()]
    }

    const NAMES: &[&str] = &[
        "Apple",
        "apple",
        "Aple",
        "Apples",
        "ApplePie",
        "Applesauce",
        "Banana",
        "Bandana",
        "Cup",
        "CupBoard",
        "Cupboard",
        "Mug",
        "Mugs",
        "Müsli",
        "Muesli",
        "Ap",
        "A",
        "Orange",
        "Oranges",
        "Orangutan",
        "SugarBox",
        "ChipsCan",
        "TomatoCan",
        "Can",
        "Cap",
        "Car",
        "Cart",
        "Straße",
        "Strasse",
    ];

    #[test]
    fn agrees_with_a_full_scan() {
        let (idx, all) = index(NAMES);
        for wanted in [
            "Aple",
            "apple",
            "APPL",
            "Appl",
            "Ap",
            "A",
            "Banan",
            "Cup",
            "cupbord",
            "Mug",
            "müsli",
            "Musli",
            "orang",
            "Oragne",
            "xyz",
            "Ca",
            "Can",
            "Straße",
            "strase",
            "Sugar",
            "Tomato",
            "Chips",
            "Applesauces",
            "pple",
            "zzzzzzzzzz",
        ] {
            assert_eq!(
                names(&idx, &all, wanted),
                scan(&all, wanted, 3),
                "suggestions for {wanted}"
            );
        }
    }

    #[test]
    fn closest_first_then_prefixes() {
        let (idx, all) = index(NAMES);
        assert_eq!(names(&idx, &all, "Aple"), vec!["Aple", "Apple", "apple"]);
        // Nothing within two edits of "Tomat" except "TomatoCan"'s prefix.
        assert_eq!(names(&idx, &all, "Tomat"), vec!["TomatoCan"]);
        assert!(names(&idx, &all, "qqqq").is_empty());
    }

    #[test]
    fn long_references_get_nothing_and_cost_nothing() {
        let (idx, all) = index(NAMES);
        let long = "a".repeat(MAX_SUGGEST_REFERENCE + 1);
        assert!(names(&idx, &all, &long).is_empty());
        // Just under the cap: searched, nothing close.
        let long = "a".repeat(MAX_SUGGEST_REFERENCE);
        assert!(names(&idx, &all, &long).is_empty());
    }

    #[test]
    fn generated_names_agree_with_a_scan() {
        let generated: Vec<&'static str> = (0..3000)
            .map(|i| &*Box::leak(format!("C{i}").into_boxed_str()))
            .collect();
        let (idx, all) = index(&generated);
        for wanted in [
            "C1234", "C12", "c999", "C", "C29999", "X123", "C1x23", "1234",
        ] {
            assert_eq!(
                names(&idx, &all, wanted),
                scan(&all, wanted, 3),
                "suggestions for {wanted}"
            );
        }
    }
}
