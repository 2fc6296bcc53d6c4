id: FetchPush
