id: MG-1
