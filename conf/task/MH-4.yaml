id: MH-4
