id: MG-4
