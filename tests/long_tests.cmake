# Labels `long` the discovered tests that take 10 s or more in a release build on a slow 2-core
# machine (2026-12-21). CI runs every test in its release pass and leaves these out of its
# ASan + UBSan pass (`ctest -LE long`), where they cost 4-5x as much: each drives code that the
# shorter tests also reach (the parsers, the solver, the service), through more data or more
# processes. The corrupt-model and LAZ round-trip tests stay in that pass: they are the only ones
# that feed their input paths real bytes. Included by ctest after the discovered tests are defined
# (a name that no longer exists is ignored, so `ctest -L long -N` is the list in force). The
# cost orders a fresh build folder's first run, longest first.
set_tests_properties(
  Cli.BenchJsonSchemaIsStable
  Cli.ClassicalCommandsLoadNoTorchPclOrGdal
  Cli.CrossBenchReadsTheTargetAsTiles
  Cli.FmrAndPointNetLkUseTheirShippedModels
  Cli.PiecewiseRegistrationReportsEveryCellAndWritesTheWarpedFusion
  Cli.QualityBenchCalibratesOnOneHalfAndReportsTheOther
  Cli.RegisterReadsAFolderOfTargetTiles
  Cli.RegisterReadsAndWritesLaz
  Cli.SimilarityRegistrationReportsTheScale
  Cli.TrainEmbedProbeContract
  Coarse.PipelineUsesItWhenNeededAndNotOtherwise
  Csf.ThreadsAndParticleBudgetKeepTheLabels
  Piecewise.ABendingBlockIsFlattenedAndAStraightOneIsLeftAsRigid
  Quality.DistantGeoreferencedCloudsAreRefusedBeforeSolving
  ServerProcess.ClientRegisterJsonIsTheCliRegisterJson
  ServerProcess.PiecewiseFansOutOverReplicasAndSurvivesOneKilled
  ServerProcess.SigkillDuringSetDefaultLeavesOneValidDefault
  ServerProcess.SigkillMidTrainingResumesWithoutADuplicateVersion
  ServerProcess.SigtermEndsTheServerWithinTheDrainWhileWorkRuns
  Service.HotSwapDuringConcurrentRegistrationsLosesNoRequest
  Service.RegisterEqualsTheInProcessCoreAndFusesEveryPoint
  Service.ReturnsTravelAndALidarSourceIsNotSurfaceMatched
  Service.TrainJobLifecycleCancelAndResumeAfterRestart
  Surface.TheChainMatchesHeightsForASurfaceModelSourceOnlyWhenAsked
  PROPERTIES LABELS long COST 30)
