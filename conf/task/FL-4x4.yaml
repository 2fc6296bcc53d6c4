id: FL-4x4
