id: FL-8x8
