"""The paper's simulated world (section 5): a SegwayRMP-style base, a rolling ball, a teacher."""
