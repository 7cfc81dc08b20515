<!-- The paper's §5.2.2 steady fractional Poisson problem A U = q on (-4,4)^2, solved
     as -A U = -q by Belos CG (the default problem of frach2). -->
<ParameterList name="FracH2">
  <Parameter name="Problem" type="string" value="Case 2 steady"/>
  <ParameterList name="Discretization">
    <Parameter name="Dimension" type="int" value="2"/>
    <Parameter name="Alpha" type="double" value="1.5"/>
    <Parameter name="Nx" type="int" value="81"/>
    <Parameter name="Grid" type="string" value="Nodal"/>
    <Parameter name="Smoothing ratio" type="double" value="2.0"/>
  </ParameterList>
  <ParameterList name="Operator">
    <Parameter name="Type" type="string" value="Dense"/>
  </ParameterList>
  <ParameterList name="Case 2 steady">
    <Parameter name="Solver" type="string" value="CG"/>
    <Parameter name="Preconditioner" type="string" value="None"/>
    <ParameterList name="Belos">
      <Parameter name="Convergence Tolerance" type="double" value="1e-10"/>
      <Parameter name="Maximum Iterations" type="int" value="20000"/>
      <Parameter name="Verbosity" type="int" value="0"/>
    </ParameterList>
  </ParameterList>
  <ParameterList name="Output">
    <Parameter name="Summary file" type="string" value="case2-steady-summary.json"/>
    <Parameter name="Profile file" type="string" value="case2-steady-profile.csv"/>
    <Parameter name="VTK file" type="string" value="case2-steady-field.vtk"/>
    <Parameter name="PNG file" type="string" value="case2-steady-field.png"/>
  </ParameterList>
</ParameterList>
