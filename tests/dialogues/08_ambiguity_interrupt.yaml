description: '"make it green" with five partners and no focus asks back (interrupt); the answer resumes the turn.'
turns:
  - user: Stitch the surround view from the sample street
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: background_stitching}]}}
      - {tool: stitch_surround_view, args: {rig: street}}
  - user: load partners from samples/street/partners.json
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: relative_pose}]}}
      - {tool: load_partners_file, args: {file: samples/street/partners.json}}
  - user: make it green
    calls:
      - tool: ask_user
        args: {question: "~which partner do you mean", options: ["car 1 (green van)", "car 2 (silver truck)", "car 3 (silver hatchback)", "car 4 (black truck)", "car 5 (silver suv)"]}
    expect:
      interrupt: [which partner, car 3]
  - resume: car 3
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: asset_management, partner_id: "3"}]}
      - {tool: set_colour, args: {partner_id: "3", colour: green}}
    expect:
      executed: [set_colour]
      partners: {"3": {color: green}, "1": {color: green}, "2": {color: silver}}
      focus: "3"
  - user: make it red
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: asset_management, partner_id: "3"}]}
      - {tool: set_colour, args: {partner_id: "3", colour: red}}
    expect:
      partners: {"3": {color: red}}
  - user: paint the truck yellow
    calls:
      - tool: ask_user
        args: {question: "~which partner do you mean", options: ["car 2 (silver truck)", "car 4 (black truck)"]}
    expect:
      interrupt: [car 2, car 4]
  - resume: "4"
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: asset_management, partner_id: "4"}]}}
      - {tool: set_colour, args: {partner_id: "4", colour: yellow}}
    expect:
      partners: {"4": {color: yellow}, "2": {color: silver}}
