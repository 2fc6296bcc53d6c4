id: MG-3
