//! Label normalisation, applied the same way to perceived and imagined labels.
//!
//! `normalize` lower-cases, turns `#`, `_`, `/` and `-` into spaces, drops every other
//! character that is not a letter (so `tv3` and `step;` become `tv` and `step`), puts each
//! word in the singular, then maps the whole phrase through a synonym table to one
//! canonical label (`couch` -> `sofa`, `fridge` -> `refrigerator`, `staircase` ->
//! `stairs`, `television` -> `tv`, ...).

/// Phrase-level synonyms, applied after singularisation. Sorted by key (checked in a test),
/// each key once.
const SYNONYMS: &[(&str, &str)] = &[
    ("arm chair", "armchair"),
    ("art", "picture"),
    ("artwork", "picture"),
    ("bath", "bathtub"),
    ("bath tub", "bathtub"),
    ("bed side table", "nightstand"),
    ("bedside table", "nightstand"),
    ("bin", "trash can"),
    ("book case", "bookshelf"),
    ("book shelf", "bookshelf"),
    ("bookcase", "bookshelf"),
    ("carpet", "rug"),
    ("chest of drawer", "dresser"),
    ("corridor", "hallway"),
    ("couch", "sofa"),
    ("counter top", "counter"),
    ("countertop", "counter"),
    ("cupboard", "cabinet"),
    ("door", "doorway"),
    ("door way", "doorway"),
    ("doorframe", "doorway"),
    ("entry way", "entryway"),
    ("flight of stair", "stairs"),
    ("fridge", "refrigerator"),
    ("garbage can", "trash can"),
    ("hall", "hallway"),
    ("hall way", "hallway"),
    ("night stand", "nightstand"),
    ("painting", "picture"),
    ("photo", "picture"),
    ("photograph", "picture"),
    ("picture frame", "picture"),
    ("pillar", "column"),
    ("plant pot", "plant"),
    ("potted plant", "plant"),
    ("sofa chair", "armchair"),
    ("sofa couch", "sofa"),
    ("sofachair", "armchair"),
    ("stair", "stairs"),
    ("stair case", "stairs"),
    ("staircase", "stairs"),
    ("stairway", "stairs"),
    ("stairwell", "stairs"),
    ("step", "stairs"),
    ("television", "tv"),
    ("trash bin", "trash can"),
    ("trashcan", "trash can"),
    ("tub", "bathtub"),
    ("wash basin", "sink"),
    ("washbasin", "sink"),
];

/// Words whose final `s` is not a plural.
const KEEP: &[&str] = &[
    "alias", "atlas", "bias", "blinds", "bus", "canvas", "chaos", "clothes", "dais", "gas",
    "glass", "jeans", "lens", "news", "pants", "scissors", "series", "shorts", "species", "stairs",
    "tennis", "trellis", "vas",
];

/// Irregular plurals.
const IRREGULAR: &[(&str, &str)] = &[
    ("children", "child"),
    ("cookies", "cookie"),
    ("feet", "foot"),
    ("halves", "half"),
    ("knives", "knife"),
    ("leaves", "leaf"),
    ("men", "man"),
    ("mice", "mouse"),
    ("movies", "movie"),
    ("people", "person"),
    ("scarves", "scarf"),
    ("shelves", "shelf"),
    ("shoes", "shoe"),
    ("teeth", "tooth"),
    ("women", "woman"),
];

/// The singular of one lower-case word.
pub fn singular(word: &str) -> std::borrow::Cow<'_, str> {
    use std::borrow::Cow;
    if let Some((_, s)) = IRREGULAR.iter().find(|(p, _)| *p == word) {
        return Cow::Borrowed(s);
    }
    if word.len() <= 3 || KEEP.contains(&word) {
        return Cow::Borrowed(word);
    }
    if let Some(stem) = word.strip_suffix("ies") {
        return Cow::Owned(format!("{stem}y"));
    }
    // "bookshelves", "shelves" (the whole word is in IRREGULAR).
    if let Some(stem) = word.strip_suffix("shelves") {
        return Cow::Owned(format!("{stem}shelf"));
    }
    for suffix in ["ches", "shes", "sses", "xes", "zzes"] {
        if word.ends_with(suffix) {
            return Cow::Borrowed(&word[..word.len() - 2]);
        }
    }
    if word.ends_with("ss") || word.ends_with("us") || word.ends_with("is") {
        return Cow::Borrowed(word);
    }
    match word.strip_suffix('s') {
        Some(stem) => Cow::Borrowed(stem),
        None => Cow::Borrowed(word),
    }
}

/// The canonical form of a label; empty when the label holds no letters.
pub fn normalize(raw: &str) -> String {
    // The cleaned text is scratch (one buffer per thread): the edge normalises every
    // detected label of every step, and only the phrase is kept.
    thread_local! {
        static CLEANED: std::cell::RefCell<String> = const { std::cell::RefCell::new(String::new()) };
    }
    CLEANED.with(|cleaned| {
        let mut cleaned = cleaned.borrow_mut();
        cleaned.clear();
        for c in raw.chars() {
            match c {
                '#' | '_' | '/' | '\\' | '-' | ' ' | '\t' => cleaned.push(' '),
                c if c.is_alphabetic() => cleaned.extend(c.to_lowercase()),
                _ => {}
            }
        }
        let mut phrase = String::with_capacity(cleaned.len());
        for word in cleaned.split_whitespace() {
            if !phrase.is_empty() {
                phrase.push(' ');
            }
            phrase.push_str(&singular(word));
        }
        if let Some(canon) = synonym(&phrase) {
            // Reuses the phrase's buffer when the canonical form fits.
            phrase.clear();
            phrase.push_str(canon);
        }
        phrase
    })
}

/// The canonical form a phrase of lower-case singular words stands for, when it is a
/// synonym (`normalize` is this after cleaning and [`singular`]).
pub fn synonym(phrase: &str) -> Option<&'static str> {
    // Hashed once: every caption word and phrase is looked up here on the edge's step.
    static TABLE: std::sync::OnceLock<std::collections::HashMap<&str, &str>> =
        std::sync::OnceLock::new();
    let table = TABLE.get_or_init(|| SYNONYMS.iter().copied().collect());
    table.get(phrase).copied()
}

/// The synonym table: (phrase of singular words, canonical form).
pub fn synonyms() -> &'static [(&'static str, &'static str)] {
    SYNONYMS
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn synonym_table_is_sorted_and_canonical_forms_are_fixed_points() {
        assert!(SYNONYMS.windows(2).all(|w| w[0].0 < w[1].0));
        for (_, canon) in SYNONYMS {
            assert_eq!(normalize(canon), *canon, "{canon} is not a fixed point");
        }
    }

    #[test]
    fn normalises_raw_matterport_labels() {
        assert_eq!(normalize("kitchen#cabinet"), "kitchen cabinet");
        assert_eq!(normalize("white bookshelves"), "white bookshelf");
        assert_eq!(normalize("bookshelves"), "bookshelf");
        assert_eq!(normalize("Kitchen_Cabinets"), "kitchen cabinet");
        assert_eq!(normalize("couch"), "sofa");
        assert_eq!(normalize("Sofa"), "sofa");
        assert_eq!(normalize("fridge"), "refrigerator");
        assert_eq!(normalize("staircase"), "stairs");
        assert_eq!(normalize("stair"), "stairs");
        assert_eq!(normalize("steps"), "stairs");
        assert_eq!(normalize("television"), "tv");
        assert_eq!(normalize("tv3"), "tv");
        assert_eq!(normalize("step;"), "stairs");
        assert_eq!(normalize("shelves"), "shelf");
        assert_eq!(normalize("benches"), "bench");
        assert_eq!(normalize("glasses"), "glass");
        assert_eq!(normalize("shoes"), "shoe");
        assert_eq!(normalize("libraries"), "library");
        assert_eq!(normalize("glass"), "glass");
        assert_eq!(normalize("cactus"), "cactus");
        assert_eq!(normalize("night#stands"), "nightstand");
        assert_eq!(normalize("  ##  "), "");
    }

    #[test]
    fn normalisation_is_idempotent_on_common_words() {
        for w in [
            "chairs", "pictures", "doors", "windows", "stairs", "tables", "lamps",
        ] {
            let once = normalize(w);
            assert_eq!(normalize(&once), once);
        }
    }
}
