id: MG-2-vec
