<!-- Accuracy of the operator: relative error of A x against the exact dense product on
     5% of the rows, for a random x, on a 2D grid of [-1, 1]^2. -->
<ParameterList name="FracH2">
  <Parameter name="Problem" type="string" value="Operator check"/>
  <ParameterList name="Discretization">
    <Parameter name="Alpha" type="double" value="1.5"/>
    <Parameter name="Nx" type="int" value="64"/>
  </ParameterList>
  <ParameterList name="Operator">
    <Parameter name="Type" type="string" value="Dense"/>
  </ParameterList>
  <ParameterList name="Operator check">
    <Parameter name="Sample fraction" type="double" value="0.05"/>
  </ParameterList>
</ParameterList>
