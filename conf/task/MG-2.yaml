id: MG-2
