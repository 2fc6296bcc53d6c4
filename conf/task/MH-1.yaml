id: MH-1
