description: Load the sample's partners file by its path; every partner is marked, then boxed (derived steps).
turns:
  - user: Stitch the surround view from the sample street
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: background_stitching}]}}
      - {tool: stitch_surround_view, args: {rig: street}}
  - user: load partners from samples/street/partners.json
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: relative_pose}]}
      - tool: load_partners_file
        args: {file: samples/street/partners.json}
    expect:
      executed: [load_partners_file, measure_box, measure_box, measure_box, measure_box, measure_box]
      partner_ids: ["1", "2", "3", "4", "5"]
      partners:
        "1": {category: van, color: green, boxed: true, visible: true, hidden: false, source: street-partners}
        "5": {category: suv, boxed: true, hidden: true}
      focus: null
      artifacts: [composite]
      reply: [loaded 5 partners]
